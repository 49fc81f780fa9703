"""Sweep and tune specs: a base scenario, axes over its fields, and the trials they make.

A spec is a YAML file (docs/sweeps.md has the schema)::

    scenario: two_iiwa_box          # a shipped scenario name or a path (relative to the spec)
    duration: 3.0                   # simulated time of each trial (default: the scenario's)
    set: {controller.weighting.cap_time: 2.0}     # fixed changes to every trial
    axes:                           # path: values (sweep)
      controller.gamma: [1.0, 2.0, 4.0]                       # a list
      controller.mu: {grid: [-4.0, -1.0], num: 4}             # evenly spaced (log: true: geometric)
      faults.grasp_offset_error: {uniform: [-0.1, 0.1], num: 5, seed: 3}   # random draws
    combine: product                # or zip (axes of one length, taken side by side)
    seeds: [0, 1, 2]                # or repeats: 3 (seeds 0, 1, 2); written to faults.seed
    timeout_s: 600                  # per-trial wall-clock budget
    outputs: [log, plots]           # per-trial files besides summary.json
    plot: {metric: rms_position_error_m, x: controller.gamma, y: controller.mu}
    tune: {...}                     # coop-drake tune (see TuneSettings)

:func:`load_spec` checks everything that can be checked before a trial runs: unknown
keys, axis paths (:func:`~coop_drake.app.sweeps.paths.parse_path`: the nearest valid
names), value types, and the scenario of every trial (each failing trial listed).
Each :class:`Trial` carries its resolved scenario as YAML text, self-contained (model
paths relative to the spec's scenario made absolute), and a key: a hash of that text
and the package version, which is what a resumed sweep looks up.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import os
import typing
from pathlib import Path

import numpy as np
import yaml

from coop_drake.app.sweeps.paths import FieldPath, check_value, parse_path, set_path
from coop_drake.app.sweeps.paths import short_repr as _short
from coop_drake.app.sweeps.spec_checks import DEFAULT_MAX_TRIALS, check_count, check_distinct, trial_count
from coop_drake.app.sweeps.spec_checks import mapping as _mapping
from coop_drake.app.sweeps.spec_checks import number as _number
from coop_drake.app.sweeps.spec_checks import pair as _pair
from coop_drake.app.sweeps.spec_checks import seed as _seed
from coop_drake.app.sweeps.spec_checks import unknown_keys as _unknown_keys
from coop_drake.config.model_files import PACKAGE_URL_SCHEME, list_models
from coop_drake.config.pose_schema import PROJECT_POSE_KEYS, TRANSFORM_POSE_KEYS
from coop_drake.config.scenario import Scenario, load_scenario, load_yaml_unique_keys, scenario_from_yaml
from coop_drake.config.yaml_loading import read_yaml_text
from coop_drake.errors import ScenarioError, SweepError

__all__ = ["Trial", "Axis", "TuneParameter", "TuneSettings", "SweepSpec", "load_spec", "package_version",
           "scenario_yaml", "SPEC_KEYS", "DEFAULT_TIMEOUT_S", "DEFAULT_SEED_PATH", "TRIAL_OUTPUTS",
           "list_specs", "spec_path", "DEFAULT_MAX_TRIALS"]

#: The keys of a spec file.
SPEC_KEYS = ("scenario", "duration", "set", "axes", "combine", "seeds", "repeats", "seed_path", "timeout_s",
             "outputs", "plot", "tune", "description")
#: Per-trial wall-clock budget (s) when a spec gives none.
DEFAULT_TIMEOUT_S = 900.0
#: The longest per-trial budget (s): a week (the hard limit's wait must stay a number ``select`` takes).
MAX_TIMEOUT_S = 7 * 24 * 3600.0
#: Where a trial's seed is written.
DEFAULT_SEED_PATH = "faults.seed"
#: Per-trial files a spec may ask for besides summary.json.
TRIAL_OUTPUTS = ("log", "plots")
_TUNE_KEYS = ("metric", "direction", "parameters", "constraints", "seed")
_CONSTRAINT_KEYS = ("completed", "no_torque_saturation", "below")
_SPECS_PACKAGE = "coop_drake.models.sweeps"


def package_version() -> str:
    """The installed coop_drake version (part of every trial key)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("coop_drake")
    except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
        return "unknown"


def list_specs() -> list[str]:
    """Names of the shipped example specs (``coop-drake sweep NAME``)."""
    from importlib import resources

    root = Path(os.fspath(typing.cast("os.PathLike[str]", resources.files(_SPECS_PACKAGE))))  # a directory
    return sorted(p.stem for p in root.glob("*.yaml"))


def spec_path(name_or_path) -> Path:
    """A spec file: a path, or the name of a shipped spec (:func:`list_specs`).

    Raises:
        FileNotFoundError: neither (the shipped names are listed).
    """
    from importlib import resources

    p = Path(name_or_path)
    if p.is_file():
        return p.resolve()
    if p.is_dir():
        raise FileNotFoundError(f"{name_or_path}: is a folder, not a spec file")
    if p.exists():
        raise FileNotFoundError(f"{name_or_path}: is not a regular file (a pipe or a device); give a spec file")
    root = Path(os.fspath(typing.cast("os.PathLike[str]", resources.files(_SPECS_PACKAGE))))  # a directory
    shipped = root / (p.name if p.suffix == ".yaml" else f"{p.name}.yaml")
    if p.parent == Path(".") and shipped.is_file():
        return shipped
    raise FileNotFoundError(f"spec file not found: {name_or_path!r} (shipped specs: {', '.join(list_specs())})")


@dataclasses.dataclass
class Axis:
    """One swept field: its path and the values it takes."""

    path: FieldPath
    values: list


@dataclasses.dataclass
class Trial:
    """One run of a sweep.

    Attributes:
        index: position in the spec's order (0, 1, ...).
        values: axis path text -> the value of this trial.
        seed: the trial's seed (None: the spec repeats nothing).
        scenario_yaml: the resolved scenario, self-contained YAML (:func:`scenario_yaml`).
        key: hash of ``scenario_yaml`` and the package version (resume looks it up).
    """

    index: int
    values: dict
    seed: int | None
    scenario_yaml: str
    key: str


@dataclasses.dataclass
class TuneParameter:
    """A searched field: a range ``[low, high]`` (``log``: sampled in log scale; an integer
    field gets integers) or a list of ``choices``."""

    path: FieldPath
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: list | None = None


@dataclasses.dataclass
class TuneSettings:
    """The ``tune:`` section.

    Attributes:
        metric: the summary.json metric to optimise (a dotted key for a nested one:
            ``load_mass.final_estimate``).
        direction: ``minimize`` or ``maximize``.
        parameters: the searched fields.
        completed: constraint: the run completed (not stopped, not timed out).
        no_torque_saturation: constraint: ``torque_saturation_fraction`` is 0.
        below: constraints ``metric <= bound``.
        seed: the TPE sampler's seed.
    """

    metric: str
    direction: typing.Literal["minimize", "maximize"]
    parameters: list
    completed: bool = True
    no_torque_saturation: bool = False
    below: dict = dataclasses.field(default_factory=dict)
    seed: int = 0


def _axis_form(form, where: str):
    """The axis written as a list, or as a ``{grid | uniform | log_uniform, num, ...}``
    mapping (its keys and ``num`` checked); ``{values: [...]}`` becomes its list."""
    if isinstance(form, dict) and set(form) <= {"values"} and "values" in form:
        form = form["values"]
    if isinstance(form, list):
        return form
    if not isinstance(form, dict):
        raise SweepError(f"{where}: give the axis's values as a list or a mapping, got {_short(form)}")
    kinds = [k for k in ("grid", "uniform", "log_uniform") if k in form]
    if len(kinds) != 1:
        raise SweepError(f"{where}: give a list of values, or one of 'values', 'grid', 'uniform', "
                         f"'log_uniform', got the keys {sorted(map(str, form))}")
    kind = kinds[0]
    _unknown_keys(form, (kind, "num", "log") if kind == "grid" else (kind, "num", "seed"), where)
    num = _number(form.get("num"), f"{where}.num", integer=True)
    if num < 1:
        raise SweepError(f"{where}.num must be >= 1, got {num}")
    return form


def _axis_size(form) -> int:
    """How many values an axis (checked by :func:`_axis_form`) has, without making them."""
    return len(form) if isinstance(form, list) else int(form["num"])


def _axis_values(path: FieldPath, form, where: str) -> list:
    """The values of an axis written as a list, ``{values}``, ``{grid, num, log}`` or
    ``{uniform | log_uniform, num, seed}``, each checked against the field's type."""
    form = _axis_form(form, where)
    if isinstance(form, list):
        values = form
    else:
        kind = next(k for k in ("grid", "uniform", "log_uniform") if k in form)
        lo, hi = _pair(form[kind], f"{where}.{kind}")
        num = form["num"]
        log = kind == "log_uniform" or bool(form.get("log", False))
        if log and lo <= 0:
            raise SweepError(f"{where}: a log-spaced range needs low > 0, got {lo}")
        if kind == "grid":
            values = (np.geomspace(lo, hi, num) if log else np.linspace(lo, hi, num)).tolist()
        else:
            rng = np.random.default_rng(_seed(form.get("seed", 0), f"{where}.seed"))
            draws = rng.uniform(np.log(lo), np.log(hi), num) if log else rng.uniform(lo, hi, num)
            values = (np.exp(draws) if log else draws).tolist()
    if not values:
        raise SweepError(f"{where}: the axis has no values")
    return [check_value(path, v, f"{where.removesuffix(str(path))}") for v in values]


def _portable(scenario: Scenario) -> Scenario:
    """The scenario with model paths and package folders relative to its file made absolute
    (shipped model names and ``package://`` URLs stay as they are), so that its YAML text
    means the same wherever it is loaded."""
    base = scenario.base_dir or "."
    shipped = set(list_models())

    def absolute(reference: str) -> str:
        if reference.startswith(PACKAGE_URL_SCHEME) or os.path.isabs(reference):
            return reference
        candidate = os.path.join(base, reference)
        if os.sep in reference or os.path.exists(candidate) or reference not in shipped:
            return os.path.abspath(candidate)
        return reference

    out = copy.deepcopy(scenario)
    for arm in out.arms:
        arm.model = absolute(arm.model)
    out.load.model = absolute(out.load.model)
    out.packages = {name: os.path.abspath(os.path.join(base, os.path.expanduser(folder)))
                    for name, folder in out.packages.items()}
    out.base_dir = ""
    return out


def scenario_yaml(scenario: Scenario) -> str:
    """The scenario as YAML text that :func:`~coop_drake.config.scenario.scenario_from_yaml`
    reads back to an equal scenario (every field written; floats round-trip exactly)."""
    data = _without_unused_pose_form(dataclasses.asdict(scenario))
    data.pop("base_dir", None)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)


def _without_unused_pose_form(data):
    """``data`` (from ``dataclasses.asdict``) with each pose written in one form: a loaded
    pose holds ``xyz``/``rpy_deg`` and ``translation: None, rotation: None`` (the
    ``schema.Transform`` form, already resolved), and a file may not mix the two."""
    if isinstance(data, list):
        return [_without_unused_pose_form(x) for x in data]
    if not isinstance(data, dict):
        return data
    unused = ()
    if set(PROJECT_POSE_KEYS) <= set(data) and all(data.get(k) is None for k in TRANSFORM_POSE_KEYS):
        unused = TRANSFORM_POSE_KEYS
    return {k: _without_unused_pose_form(v) for k, v in data.items() if k not in unused}


def _trial_key(text: str) -> str:
    return hashlib.sha256(f"coop_drake {package_version()}\n{text}".encode()).hexdigest()


@dataclasses.dataclass
class SweepSpec:
    """A loaded spec (:func:`load_spec`); :meth:`trials` expands it."""

    source: str
    scenario_ref: str
    base: Scenario
    duration: float | None
    fixed: list
    axes: list
    combine: str
    seeds: list | None
    seed_path: FieldPath
    timeout_s: float
    outputs: list
    plot: dict
    tune: TuneSettings | None
    description: str = ""

    @property
    def name(self) -> str:
        return Path(self.source).stem

    def resolve(self, values: dict, seed: int | None, where: str = "") -> str:
        """The YAML text of the base scenario with the fixed changes, ``values`` (FieldPath
        -> value), the seed and the duration written in.

        Raises:
            SweepError: a value of the wrong type or an index the scenario does not have.
        """
        scenario = copy.deepcopy(self.base)
        for path, value in list(self.fixed) + list(values.items()):
            set_path(scenario, path, value, where)
        if seed is not None:
            set_path(scenario, self.seed_path, seed, where)
        if self.duration is not None:
            scenario.duration = float(self.duration)
        return scenario_yaml(scenario)

    def make_trial(self, index: int, values: dict, seed: int | None) -> tuple[Trial | None, str | None]:
        """One trial, validated: ``(trial, None)``, or ``(None, why it is invalid)``."""
        shown = ", ".join(f"{p} = {v!r}" for p, v in list(values.items())[:6])
        shown += f", ... ({len(values)} values)" if len(values) > 6 else ""
        label = f"trial {index} ({shown}{', ' if shown and seed is not None else ''}" \
                f"{f'seed {seed}' if seed is not None else ''})"
        try:
            text = self.resolve(values, seed)
            scenario_from_yaml(text, label)
        except (SweepError, ScenarioError) as e:
            message = str(e)
            return None, message if message.startswith(label) else f"{label}: {message}"
        return Trial(index, {str(p): v for p, v in values.items()}, seed, text, _trial_key(text)), None

    def check_tune(self) -> None:
        """Checks, before any tune trial runs, that each end of each ``tune.parameters`` range
        (or each of its choices), set alone on the base scenario, makes a valid scenario.

        Raises:
            SweepError: one does not (the parameter, the value and why are named).
        """
        assert self.tune is not None  # the caller checked it
        seed = self.seeds[0] if self.seeds else None
        for p in self.tune.parameters:
            if p.choices is not None:
                ends = list(p.choices)
            else:
                assert p.low is not None and p.high is not None  # a range has both
                ends = [int(p.low), int(p.high)] if p.path.leaf is int else [p.low, p.high]
            for value in ends:
                label = f"{self.source}: tune.parameters.{p.path} = {value!r}"
                try:
                    scenario_from_yaml(self.resolve({p.path: value}, seed, f"{label}: "), label)
                except (SweepError, ScenarioError) as e:
                    message = str(e)
                    raise SweepError(message if message.startswith(label) else f"{label}: {message}") from None

    def points(self) -> list[dict]:
        """The axis points in order (FieldPath -> value): the product of the axes, or
        their values side by side (``combine: zip``); one empty point without axes."""
        if not self.axes:
            return [{}]
        columns = [[(a.path, v) for v in a.values] for a in self.axes]
        rows = itertools.product(*columns) if self.combine == "product" else zip(*columns)
        return [dict(row) for row in rows]

    @property
    def count(self) -> int:
        """How many trials :meth:`trials` makes (counted, none made)."""
        return trial_count([len(a.values) for a in self.axes], self.combine,
                           len(self.seeds) if self.seeds is not None else 1)

    def trials(self, progress: bool = False) -> list[Trial]:
        """Every trial, each validated before any runs (``progress``: a progress bar on
        stderr while a spec of :data:`PROGRESS_FROM` trials or more is checked).

        Raises:
            SweepError: one or more trials are invalid; the message lists each (with why).
        """
        trials: list[Trial] = []
        problems: list[str] = []
        bar = _checking_bar(self.count) if progress and self.count >= PROGRESS_FROM else None
        for point in self.points():
            for seed in self.seeds if self.seeds is not None else [None]:
                trial, problem = self.make_trial(len(trials) + len(problems), point, seed)
                if problem is None:
                    assert trial is not None  # make_trial gives a trial or a problem
                    trials.append(trial)
                else:
                    problems.append(problem)
                if bar is not None:
                    bar.update(1)
        if bar is not None:
            bar.close()
        first: dict[str, Trial] = {}
        for trial in trials:
            other = first.setdefault(trial.key, trial)
            if other is not trial:
                def shown(t: Trial) -> str:
                    values = ", ".join(f"{p} = {v!r}" for p, v in t.values.items())
                    return f"trial {t.index} ({values}{', ' if values and t.seed is not None else ''}" \
                           f"{f'seed {t.seed}' if t.seed is not None else ''})"
                problems.append(f"{shown(trial)} is the same scenario as {shown(other)}; give each value once "
                                "(a trial is identified by its scenario)")
        if problems:
            listed = "\n  ".join(problems[:50]) + (f"\n  ... and {len(problems) - 50} more"
                                                   if len(problems) > 50 else "")
            raise SweepError(f"{self.source}: {len(problems)} of {self.count} trials are invalid, "
                             f"nothing was run:\n  {listed}")
        return trials


#: From how many trials :meth:`SweepSpec.trials` shows its progress (~55 ms a trial: 10 s).
PROGRESS_FROM = 200


def _checking_bar(total: int):
    """A progress bar on stderr for checking ``total`` trials (tqdm, of the sweep extra; a
    line without it)."""
    import sys

    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - the extra missing
        print(f"checking the scenarios of {total:,} trials", file=sys.stderr, flush=True)
        return None
    return tqdm(total=total, file=sys.stderr, unit="trial", desc="checking the trials' scenarios", dynamic_ncols=True)


def _load_tune(data, where: str) -> TuneSettings:
    _mapping(data, _TUNE_KEYS, where, "a mapping")
    metric = data.get("metric")
    if not isinstance(metric, str) or not metric:
        raise SweepError(f"{where}.metric must name a summary.json metric, e.g. rms_position_error_m")
    direction = data.get("direction", "minimize")
    if direction not in ("minimize", "maximize"):
        raise SweepError(f"{where}.direction must be 'minimize' or 'maximize', got {direction!r}")
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise SweepError(f"{where}.parameters must map field paths to {{low, high[, log]}} or {{choices}}")
    parameters = []
    for text, form in params.items():
        pwhere = f"{where}.parameters.{text}"
        path = parse_path(text, where)
        if not isinstance(form, dict):
            raise SweepError(f"{pwhere} must be {{low: .., high: .., log: false}} or {{choices: [...]}}")
        if "choices" in form:
            _unknown_keys(form, ("choices",), pwhere)
            if not isinstance(form["choices"], list) or not form["choices"]:
                raise SweepError(f"{pwhere}.choices must be a non-empty list")
            parameters.append(TuneParameter(path, choices=[check_value(path, v,
                                                                       f"{pwhere}: ") for v in form["choices"]]))
            continue
        _unknown_keys(form, ("low", "high", "log"), pwhere)
        lo, hi = _pair([form.get("low"), form.get("high")], f"{pwhere} [low, high]")
        check_value(path, int(lo) if path.leaf is int else lo, f"{pwhere}: ")
        log = bool(form.get("log", False))
        if log and lo <= 0:
            raise SweepError(f"{pwhere}: log: true needs low > 0, got {lo}")
        parameters.append(TuneParameter(path, lo, hi, log))
    constraints = _mapping(data.get("constraints", {}) or {}, _CONSTRAINT_KEYS, f"{where}.constraints", "a mapping")
    below = constraints.get("below", {}) or {}
    if not isinstance(below, dict):
        raise SweepError(f"{where}.constraints.below must map metric names to upper bounds")
    for name, bound in below.items():
        _number(bound, f"{where}.constraints.below.{name}")
    return TuneSettings(metric, direction, parameters, bool(constraints.get("completed", True)),
                        bool(constraints.get("no_torque_saturation", False)),
                        {str(k): float(v) for k, v in below.items()},
                        _seed(data.get("seed", 0), f"{where}.seed", 2**32))


def load_spec(name_or_path, max_trials: int = DEFAULT_MAX_TRIALS) -> SweepSpec:
    """Reads and checks a spec file (see the module docstring); the trials are checked by
    :meth:`SweepSpec.trials`.

    Args:
        name_or_path: a spec file or a shipped spec's name.
        max_trials: the most trials the spec may make (counted before any is made).

    Raises:
        FileNotFoundError: the spec or its scenario does not exist.
        SweepError: an unknown key, a bad axis path or value (named, with the nearest
            valid field names), or an invalid base scenario.
    """
    path = spec_path(name_or_path)
    source = str(path)
    try:
        data = load_yaml_unique_keys(read_yaml_text(path, "sweep spec"), source)
    except ScenarioError as e:
        raise SweepError(str(e)) from None
    if data is None:
        raise SweepError(f"{source}: the file is empty; a sweep spec needs at least 'scenario:' (docs/sweeps.md)")
    _mapping(data, SPEC_KEYS, source, "a YAML mapping (a sweep spec)")
    ref = data.get("scenario")
    if not isinstance(ref, str) or not ref:
        raise SweepError(f"{source}: 'scenario' must name the base scenario (a shipped name or a YAML path)")
    local = path.parent / ref
    try:
        base = _portable(load_scenario(str(local) if local.is_file() else ref))
    except ScenarioError as e:
        raise SweepError(f"{source}: the base scenario {ref!r} is invalid: {e}") from None
    duration = data.get("duration")
    if duration is not None:
        duration = _number(duration, f"{source}: duration")
        try:
            base.run_duration(duration)
        except ValueError as e:
            raise SweepError(f"{source}: {e}") from None
    fixed_data = data.get("set", {}) or {}
    if not isinstance(fixed_data, dict):
        raise SweepError(f"{source}: 'set' must map field paths to values")
    fixed = [(p, check_value(p, v, f"{source}: set: ")) for p, v in
             ((parse_path(t, f"{source}: set"), v) for t, v in fixed_data.items())]
    axes_data = data.get("axes", {}) or {}
    if not isinstance(axes_data, dict):
        raise SweepError(f"{source}: 'axes' must map field paths to their values")
    axis_paths = [(text, parse_path(text, f"{source}: axes")) for text in axes_data]
    forms = {text: _axis_form(form, f"{source}: axes.{text}") for text, form in axes_data.items()}
    sizes = {text: _axis_size(form) for text, form in forms.items()}
    combine = data.get("combine", "product")
    if combine not in ("product", "zip"):
        raise SweepError(f"{source}: combine must be 'product' or 'zip', got {_short(combine)}")
    if combine == "zip" and len(set(sizes.values())) > 1:
        lengths = ", ".join(f"{t}: {n}" for t, n in sizes.items())
        raise SweepError(f"{source}: combine: zip needs axes of one length, got {lengths}")
    if "seeds" in data and "repeats" in data:
        raise SweepError(f"{source}: give 'seeds' or 'repeats', not both")
    if "seeds" in data and (not isinstance(data["seeds"], list) or not data["seeds"]):
        raise SweepError(f"{source}: seeds must be a non-empty list of integers")
    repeats = None
    if "repeats" in data:
        repeats = _number(data["repeats"], f"{source}: repeats", integer=True)
        if repeats < 1:
            raise SweepError(f"{source}: repeats must be >= 1, got {repeats}")
    n_seeds = len(data["seeds"]) if "seeds" in data else repeats or 1
    check_count(source, sizes, combine, n_seeds, max_trials)
    axes = [Axis(p, _axis_values(p, forms[text], f"{source}: axes.{p}")) for text, p in axis_paths]
    seeds = None
    if "seeds" in data:
        seeds = [_seed(s, f"{source}: seeds entry") for s in data["seeds"]]
    elif repeats is not None:
        seeds = list(range(repeats))
    seed_path = parse_path(data.get("seed_path", DEFAULT_SEED_PATH), f"{source}: seed_path")
    if seed_path.leaf is not int:
        raise SweepError(f"{source}: seed_path {seed_path} must name an integer field")
    timeout = _number(data.get("timeout_s", DEFAULT_TIMEOUT_S), f"{source}: timeout_s")
    if not 0 < timeout <= MAX_TIMEOUT_S:
        raise SweepError(f"{source}: timeout_s must be in (0, {MAX_TIMEOUT_S:g}] s, got {timeout:g}")
    outputs = data.get("outputs", []) or []
    if not isinstance(outputs, list) or any(o not in TRIAL_OUTPUTS for o in outputs):
        raise SweepError(f"{source}: outputs must be a list of {', '.join(TRIAL_OUTPUTS)}, got {outputs!r}")
    plot = _mapping(data.get("plot", {}) or {}, ("metric", "x", "y"), f"{source}: plot", "a mapping")
    columns = [text for text, _ in axis_paths] + ["seed"]
    for key in ("metric", "x", "y"):
        if key in plot and not (isinstance(plot[key], str) and plot[key]):
            raise SweepError(f"{source}: plot.{key} must name a {'metric' if key == 'metric' else 'axis'}, got "
                             f"{_short(plot[key])}")
        if key != "metric" and key in plot and plot[key] not in columns:
            raise SweepError(f"{source}: plot.{key} {plot[key]!r} is not an axis of the spec; give one of "
                             f"{', '.join(columns)}")
    tune = _load_tune(data["tune"], f"{source}: tune") if "tune" in data else None
    named = [("set", p) for p, _ in fixed] + [("axes", p) for _, p in axis_paths]
    named += [("seed_path", seed_path)] if seeds is not None else []
    named_tune = [("tune.parameters", p.path) for p in tune.parameters] if tune is not None else []
    check_distinct(source, named, base)
    if tune is not None:  # tune runs no axes: its parameters may repeat an axis, not what every trial sets
        check_distinct(source, [n for n in named if n[0] != "axes"] + named_tune, base)
    return SweepSpec(source, ref, base, None if duration is None else float(duration), fixed, axes, combine, seeds,
                     seed_path, float(timeout), list(outputs), dict(plot), tune, str(data.get("description", "")))
