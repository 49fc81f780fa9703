import math

import numpy as np
import pytest

from coop_drake.errors import RunError
from coop_drake.law.weighting import LOG_W_LIMIT, WeightingSchedule, WeightOverflowError

SCHEDULES = [
    WeightingSchedule("exponential", 2.0),
    WeightingSchedule("capped", 2.0, w_max=50.0, t_blend=0.5),
    WeightingSchedule("capped", 1.5, t1=0.8),
]


@pytest.mark.parametrize("ws", SCHEDULES)
def test_rate_is_dlogw_dt(ws):
    h = 1e-6
    for t in np.linspace(0.0, 3.0, 61):
        fd = (math.log(ws.weight(t + h)) - math.log(ws.weight(t - h))) / (2 * h)
        assert abs(ws.rate(t) - fd) < 1e-6, t
        w, lam_t = ws.weight_and_rate(t)
        assert isinstance(w, float) and isinstance(lam_t, float)
        assert w == ws.weight(t) and lam_t == ws.rate(t)


@pytest.mark.parametrize("ws", SCHEDULES)
def test_continuity(ws):
    ts = np.linspace(0.0, 4.0, 40001)
    lw = np.array([ws.log_weight(t) for t in ts])
    lam = np.array([ws.rate(t) for t in ts])
    assert np.max(np.abs(np.diff(lw))) < 1.1 * ws.lam * (ts[1] - ts[0])
    assert np.max(np.abs(np.diff(lam))) < 1e-2  # lambda_t continuous (piecewise linear)
    assert np.all(lam >= 0) and np.all(np.diff(lw) >= 0)


def test_capped_parameters():
    ws = WeightingSchedule("capped", 2.0, w_max=50.0, t_blend=0.5)
    assert ws.t1 == pytest.approx(math.log(50.0) / 2.0 - 0.25)
    assert ws.weight(100.0) == pytest.approx(50.0)
    assert ws.rate(100.0) == 0.0
    assert ws.weight(ws.t1) == pytest.approx(math.exp(2.0 * ws.t1))
    assert ws.rate(ws.t1 + 0.25) == pytest.approx(1.0)  # linear fall
    assert ws.max_time() == math.inf
    ws2 = WeightingSchedule("capped", 1.5, t1=0.8)
    assert ws2.t_blend == pytest.approx(1 / 1.5)
    assert ws2.weight(1e9) == pytest.approx(math.exp(1.5 * (0.8 + 0.5 / 1.5)))
    assert math.isfinite(ws2.weight(1e300))


def test_exponential_refuses_overflow():
    ws = WeightingSchedule("exponential", 10.0)
    tmax = ws.max_time()
    assert tmax == pytest.approx(LOG_W_LIMIT / 10.0)
    w = ws.weight(tmax)
    assert math.isfinite(w * w)
    assert ws.weight(1.0) == math.exp(10.0)
    with pytest.raises(WeightOverflowError, match="t = 40.*lam = 10"):
        ws.weight(40.0)
    with pytest.raises(OverflowError):
        ws.rate(tmax * 1.01)
    with pytest.raises(RunError):  # a failure while running (coop_drake.errors)
        ws.weight(1e6)


def test_constructor_errors():
    with pytest.raises(ValueError, match="kind"):
        WeightingSchedule("linear", 1.0)
    with pytest.raises(ValueError, match="lam"):
        WeightingSchedule("exponential", -0.1)
    with pytest.raises(ValueError, match="lam"):
        WeightingSchedule("exponential", float("nan"))
    with pytest.raises(ValueError, match="exactly one"):
        WeightingSchedule("capped", 1.0)
    with pytest.raises(ValueError, match="exactly one"):
        WeightingSchedule("capped", 1.0, w_max=10.0, t1=1.0)
    with pytest.raises(ValueError, match="w_max"):
        WeightingSchedule("capped", 1.0, w_max=1.1, t_blend=1.0)
    with pytest.raises(ValueError, match="w_max"):
        WeightingSchedule("capped", 1.0, w_max=1e200)
    with pytest.raises(ValueError, match="t_blend"):
        WeightingSchedule("capped", 1.0, w_max=10.0, t_blend=0.0)
    with pytest.raises(ValueError, match="t1"):
        WeightingSchedule("capped", 1.0, t1=-1.0)
    with pytest.raises(ValueError, match="capped"):
        WeightingSchedule("exponential", 1.0, w_max=10.0)


@pytest.mark.parametrize("ws", SCHEDULES)
def test_rho_dot_identity(ws):
    """rho = w (qdot - v_r); a_r = v_r_dot + lambda_t (v_r - qdot) => rho_dot = w (qddot - a_r)."""
    def q_dot(t):
        return np.array([np.sin(1.3 * t), np.cos(0.7 * t) * t, 0.2 * t ** 3])

    def q_ddot(t):
        return np.array([1.3 * np.cos(1.3 * t), np.cos(0.7 * t) - 0.7 * t * np.sin(0.7 * t),
                         0.6 * t ** 2])

    def v_r(t):
        return np.array([np.exp(-t), np.sin(2 * t), 1.0 + t])

    def v_r_dot(t):
        return np.array([-np.exp(-t), 2 * np.cos(2 * t), 1.0])

    def rho(t):
        return ws.weight(t) * (q_dot(t) - v_r(t))  # eq. (36)

    h = 1e-6
    for t in np.linspace(0.05, 3.0, 30):
        a_r = v_r_dot(t) + ws.rate(t) * (v_r(t) - q_dot(t))  # eq. (42), lambda -> lambda_t
        analytic = ws.weight(t) * (q_ddot(t) - a_r)  # eq. (40)
        fd = (rho(t + h) - rho(t - h)) / (2 * h)
        np.testing.assert_allclose(fd, analytic, rtol=1e-6, atol=1e-6 * ws.weight(t))


@pytest.mark.parametrize("kind", ["exponential", "capped"])
def test_zero_lambda_is_plain_slotine_li(kind):
    """lambda = 0 (the ablation) gives w = 1 and lambda_t = 0 at every time, no overflow."""
    ws = WeightingSchedule(kind, 0.0) if kind == "exponential" else WeightingSchedule(kind, 0.0, t1=2.0)
    for t in (0.0, 1.0, 50.0, 1e6):
        assert ws.weight(t) == 1.0 and ws.rate(t) == 0.0
    assert ws.max_time() == float("inf")
