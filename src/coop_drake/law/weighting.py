"""The weighting function ``w_t`` of eqs. (36)-(47), with a bounded alternative.

The paper uses ``w_t = exp(lambda t)`` in ``rho_r = w_t (qdot - v_r)`` (36),
``rho_o = w_t (xdot - v_o)`` (37) and the update laws (46)-(47)
``dP/dt = -Gamma^{-1} Y^T rho w_t = -Gamma^{-1} Y^T (qdot - v_r) w_t^2``. The
adaptation gain therefore grows like ``exp(2 lambda t)``: it overflows float64
once ``2 lambda t > ~709`` and, long before that, makes the 1 ms discretised
loop stiff.

Key identity (holds for ANY positive differentiable ``w_t``). Define the rate
``lambda_t := wdot / w = d(log w)/dt`` and, replacing ``lambda`` by ``lambda_t``
in eqs. (42)-(43),

    a_r = dv_r/dt + lambda_t (v_r - qdot),    a_o = dv_o/dt + lambda_t (v_o - xdot).

Then, with ``rho_r = w (qdot - v_r)``,

    d rho_r/dt = wdot (qdot - v_r) + w (qddot - dv_r/dt)
               = w [qddot - dv_r/dt - lambda_t (v_r - qdot)] = w (qddot - a_r),

which is exactly eq. (40) (and likewise eq. (41) for ``rho_o``). The proof of
Theorem 1 (eqs. 48-59) only uses (36)-(41) and the update laws with the same
``w_t``, so ``Vdot = -rho_r^T K_r rho_r - rho_o^T K_o rho_o`` and bounded
``P_hat`` hold for every schedule below. Corollary 1's ``exp(-lambda t)``
convergence rate of ``qdot - v_r = rho_r / w`` holds only while
``lambda_t = lambda``; once ``w`` is capped the guarantee reverts to
``rho in L2 cap Linf`` (square-integrable velocity errors).

Schedules (``kind``):

* ``"exponential"``: ``w = exp(lambda t)``, ``lambda_t = lambda``. Refuses (raises
  :class:`WeightOverflowError`) for ``lambda t > LOG_W_LIMIT`` (so that ``w**2``
  in eq. (46) stays finite); :meth:`WeightingSchedule.max_time` gives the bound.
* ``"capped"``: ``log w = lambda t`` for ``t <= t1``; on ``[t1, t1 + t_blend]``
  a C1 quadratic blend, ``log w = lambda t1 + lambda (tau - tau^2 / (2 t_blend))``,
  ``tau = t - t1``, so ``lambda_t = lambda (1 - tau / t_blend)`` falls linearly
  to 0; afterwards ``w = w_max = exp(lambda (t1 + t_blend / 2))`` and
  ``lambda_t = 0``. Parametrised by ``w_max`` (the primary parameter; ``t1`` is
  derived) or alternatively by ``t1``; ``t_blend`` defaults to ``1 / lambda``.
  ``log w`` is C1 (``lambda_t`` is continuous, piecewise linear).
"""

from __future__ import annotations

import math
from typing import cast

from coop_drake.errors import WeightOverflowError

__all__ = ["WeightingSchedule", "WeightOverflowError", "LOG_W_LIMIT"]

#: Largest allowed ``log w``: ``w**2`` must stay below the float64 maximum
#: (``log(max) / 2 = 354.89...``); the margin of 1 (a factor e^2 ~ 7.4 on
#: ``w**2``) keeps products like ``w**2 * |Y^T (qdot - v_r)|`` finite.
LOG_W_LIMIT = 0.5 * math.log(1.7976931348623157e308) - 1.0



class WeightingSchedule:
    """Scalar weighting ``w_t`` and its rate ``lambda_t = wdot / w``.

    Args:
        kind: ``"exponential"`` or ``"capped"``.
        lam: ``lambda >= 0``, the initial exponential rate (eqs. 36, 42).
            ``lambda = 0`` gives ``w = 1`` for every kind: the plain Slotine–Li
            weighting (no exponential rate), used as an ablation.
        w_max: for ``"capped"``: the final constant weight, ``> exp(lam * t_blend / 2)``
            and ``<= exp(LOG_W_LIMIT)``. Exactly one of ``w_max``/``t1`` must be given.
        t1: for ``"capped"``: end of the pure exponential phase (``>= 0``).
        t_blend: for ``"capped"``: duration of the blend (``> 0``), default ``1 / lam``.

    Raises:
        ValueError: bad ``kind``, non-positive/non-finite ``lam``/``t_blend``,
            inconsistent or out-of-range ``w_max``/``t1``.
    """

    __slots__ = ("kind", "lam", "t1", "t_blend", "log_w_max", "_t2")

    def __init__(self, kind: str = "capped", lam: float = 1.0, *, w_max: float | None = None,
                 t1: float | None = None, t_blend: float | None = None):
        if kind not in ("exponential", "capped"):
            raise ValueError(f"kind must be 'exponential' or 'capped'; got {kind!r}")
        lam = float(lam)
        if not (math.isfinite(lam) and lam >= 0):
            raise ValueError(f"lam must be finite and >= 0; got {lam}")
        self.kind = kind
        self.lam = lam
        if lam == 0.0:  # w = 1 always: t1 = inf keeps log w = lam t = 0 and rate 0
            self.t1 = self.t_blend = self._t2 = math.inf
            self.log_w_max = 0.0
            return
        if kind == "exponential":
            if w_max is not None or t1 is not None or t_blend is not None:
                raise ValueError("w_max, t1 and t_blend apply to kind='capped' only")
            self.t1 = self.t_blend = self._t2 = math.inf
            self.log_w_max = LOG_W_LIMIT
            return
        t_blend = 1.0 / lam if t_blend is None else float(t_blend)
        if not (math.isfinite(t_blend) and t_blend > 0):
            raise ValueError(f"t_blend must be finite and > 0; got {t_blend}")
        if (w_max is None) == (t1 is None):
            raise ValueError("kind='capped' needs exactly one of w_max or t1")
        if w_max is not None:
            w_max = float(w_max)
            if not (math.isfinite(w_max) and w_max > 0):
                raise ValueError(f"w_max must be finite and > 0; got {w_max}")
            log_w_max = math.log(w_max)
            t1 = log_w_max / lam - 0.5 * t_blend
            if t1 < 0:
                raise ValueError(f"w_max = {w_max} is too small for the blend: need "
                                 f"w_max >= exp(lam * t_blend / 2) = {math.exp(0.5 * lam * t_blend):.6g}"
                                 " (shorten t_blend)")
        else:  # t1 is not None: exactly one of w_max, t1 is given (checked above)
            t1 = float(cast(float, t1))
            if not (math.isfinite(t1) and t1 >= 0):
                raise ValueError(f"t1 must be finite and >= 0; got {t1}")
            log_w_max = lam * (t1 + 0.5 * t_blend)
        if log_w_max > LOG_W_LIMIT:
            raise ValueError(f"w_max = exp({log_w_max:.6g}) exceeds exp(LOG_W_LIMIT = "
                             f"{LOG_W_LIMIT:.6g}); w_max**2 would overflow float64")
        self.t1 = t1
        self.t_blend = t_blend
        self.log_w_max = log_w_max
        self._t2 = t1 + t_blend

    def __repr__(self) -> str:
        if self.kind == "exponential":
            return f"WeightingSchedule('exponential', lam={self.lam})"
        return (f"WeightingSchedule('capped', lam={self.lam}, t1={self.t1}, "
                f"t_blend={self.t_blend}, w_max={math.exp(self.log_w_max):.6g})")

    def max_time(self) -> float:
        """Largest ``t`` for which :meth:`weight` succeeds (``inf`` for ``"capped"``)."""
        if self.kind != "exponential" or self.lam == 0.0:
            return math.inf
        return LOG_W_LIMIT / self.lam

    def log_weight(self, t: float) -> float:
        """``log w_t``.

        Raises:
            WeightOverflowError: ``"exponential"`` and ``lam * t > LOG_W_LIMIT``.
        """
        lam = self.lam
        if t <= self.t1:
            lw = lam * t  # eq. (36): w_t = exp(lambda t)
            if lw > LOG_W_LIMIT:
                raise WeightOverflowError(
                    f"w_t = exp(lam * t) with t = {t}, lam = {lam}: lam * t = {lw:.6g} > "
                    f"{LOG_W_LIMIT:.6g}, so w_t**2 in the update law (46) would overflow "
                    f"float64 (max_time() = {self.max_time():.6g}); use kind='capped'")
            return lw
        if t < self._t2:
            tau = t - self.t1
            return lam * (self.t1 + tau - tau * tau / (2.0 * self.t_blend))
        return self.log_w_max

    def weight(self, t: float) -> float:
        """``w_t`` (float). See :meth:`log_weight` for the overflow refusal."""
        return math.exp(self.log_weight(t))

    def rate(self, t: float) -> float:
        """``lambda_t = wdot / w = d(log w)/dt`` (float); replaces ``lambda`` in eqs. (42)-(43).

        Raises:
            WeightOverflowError: ``"exponential"`` beyond :meth:`max_time` (the
                weight it belongs to is not representable).
        """
        if t <= self.t1:
            if self.kind == "exponential" and self.lam * t > LOG_W_LIMIT:
                self.log_weight(t)  # raises with the message
            return self.lam
        if t < self._t2:
            return self.lam * (1.0 - (t - self.t1) / self.t_blend)
        return 0.0

    def weight_and_rate(self, t: float) -> tuple[float, float]:
        """``(w_t, lambda_t)`` in one call."""
        return math.exp(self.log_weight(t)), self.rate(t)
