"""Experiments that reproduce the guarantees of Zribi, Ahmad & Luo (1996).

Each experiment is a module with a ``run(output, *, duration=None, scenario=None, ...)``
function that simulates, writes PNG figures and a ``results.json`` into
``output`` and returns the results dict:

* ``claims`` — Theorem 1 (eqs. 54–59, also eq. 59 as an equality), Corollary 1, Theorem 2
  (eq. 60, 16; also under disturbances), Proposition 5 (eqs. 88–91), Propositions 1–3,
  assumptions A1 and A4, and e → 0, measured;
* ``ablations`` — the adaptive law against five variants with one part removed;
* ``weighting`` — the exact w_t = e^{λt} against the capped weighting over a long horizon;
* ``payload_change`` — the load mass changes by +50 % during a hold; re-adaptation;
* ``self_motion`` — the load held still while the arms move on their self-motion
  manifolds to the minimiser of H_i (eq. 88; the paper's Figure 1);
* ``excitation`` — the rank of the stacked regressor of eqs. (17)–(18) along a run and the
  error of the identifiable parameter combinations, point-to-point against multisine.
* ``baselines`` — the adaptive law against joint PD + gravity, computed torque with
  integral action and Cartesian impedance, with wrong parameters and a payload change.
* ``robust_adaptation`` — the paper's update laws against σ-modification, a dead zone on ρ
  and projection onto physically consistent estimates (none of them in the paper), under
  q̇ noise, a wrist-sensor bias and a payload change.

Use :func:`run_experiment` (also ``coop-drake experiment NAME``).
"""

from __future__ import annotations

import importlib

from coop_drake.errors import ExperimentError

EXPERIMENTS = ("claims", "ablations", "weighting", "payload_change", "self_motion", "excitation", "baselines",
               "robust_adaptation")

__all__ = ["EXPERIMENTS", "ExperimentError", "run_experiment"]


def run_experiment(name: str, output, duration: float | None = None, scenario: str | None = None, **options) -> dict:
    """Runs experiment ``name`` and writes its figures and ``results.json`` into ``output``.

    Args:
        name: one of :data:`EXPERIMENTS`.
        output: output folder (created if missing).
        duration: simulated time of each run (s); default: the experiment's own.
        scenario: scenario name or YAML path; default: the experiment's own.
        **options: experiment-specific keyword arguments (see each module's ``run``).

    Returns:
        The results dict written to ``results.json``.

    Raises:
        ExperimentError: unknown name, bad duration or unknown option.
    """
    if name not in EXPERIMENTS:
        raise ExperimentError(f"unknown experiment {name!r}; choose one of: {', '.join(EXPERIMENTS)}")
    if duration is not None:
        from coop_drake.numerics.checks import (
            positive_seconds,  # here: numerics imports numba (the CLI lists EXPERIMENTS)
        )

        try:
            duration = positive_seconds("duration", duration)
        except ValueError as e:
            raise ExperimentError(str(e)) from None
    module = importlib.import_module(f"coop_drake.app.experiments.{name}")
    import inspect

    allowed = set(inspect.signature(module.run).parameters) - {"output", "duration", "scenario"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ExperimentError(f"experiment {name!r} has no option(s) {unknown}; "
                              f"its options: {sorted(allowed) or 'none'}")
    return module.run(output, duration=duration, scenario=scenario, **options)
