"""An analytic load motion with its exact wrench, and a coop-drake log of it, for the tests of
the load identification (:mod:`coop_drake.dynamics.load_identification`, ``coop-drake identify``).

The motion: position p(t) = p0 + A ⊙ sin(ω_p t), orientation R(t) = Rz(θ1) Ry(θ2) Rx(θ3) with
θ_i = a_i sin(ν_i t): every derivative in closed form, so the wrench F_o = Y_o(R, ω, ẋ, ẍ) P_o
(eq. 18) is exact at each sample, with no numerical differentiation anywhere.
"""

from __future__ import annotations

import numpy as np

from coop_drake.dynamics.load_regressor import load_regressor

GRAVITY = np.array([0.0, 0.0, -9.81])
#: The box of two_iiwa_box: 5 kg, 0.30 x 0.20 x 0.15 m (its SDF's values).
BOX = np.array([5.0, 0.026041667, 0.046875, 0.054166667, 0.0, 0.0, 0.0])
#: two_iiwa_box's grasp offsets (load frame): the end faces.
BOX_GRASPS = np.array([[-0.15, 0.0, 0.0], [0.15, 0.0, 0.0]])


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (0, 2), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    sign = -1.0 if axis == 1 else 1.0
    R[..., i, j] = -sign * s
    R[..., j, i] = sign * s
    return R


def analytic_motion(t: np.ndarray, *, rotate: bool = True, translate: bool = True) -> dict:
    """R (N, 3, 3), p, v, a, ω, α (N, 3) of the analytic motion at times t (N,)."""
    t = np.asarray(t, float)
    A = np.array([0.03, 0.03, 0.03]) if translate else np.zeros(3)
    wp = 2 * np.pi * np.array([0.25, 0.5, 0.75])
    p = np.array([0.0, 0.0, 0.95]) + A * np.sin(np.outer(t, wp))
    v = A * wp * np.cos(np.outer(t, wp))
    a = -A * wp ** 2 * np.sin(np.outer(t, wp))
    amp = np.radians([6.0, 5.0, 7.0]) if rotate else np.zeros(3)
    nu = 2 * np.pi * np.array([0.5, 0.75, 1.25])
    th = amp * np.sin(np.outer(t, nu))
    thd = amp * nu * np.cos(np.outer(t, nu))
    thdd = -amp * nu ** 2 * np.sin(np.outer(t, nu))
    Rz, Ry, Rx = (_axis_rotation(2, th[:, 0]), _axis_rotation(1, th[:, 1]), _axis_rotation(0, th[:, 2]))
    R = Rz @ Ry @ Rx
    ez, ey, ex = np.eye(3)[2], np.eye(3)[1], np.eye(3)[0]
    e1 = np.broadcast_to(ez, (t.size, 3))  # ω = θ1' e_z + θ2' Rz e_y + θ3' Rz Ry e_x
    e2 = Rz @ ey
    e3 = (Rz @ Ry) @ ex
    w = thd[:, :1] * e1 + thd[:, 1:2] * e2 + thd[:, 2:3] * e3
    w1 = thd[:, :1] * e1  # angular velocity of the frame Rz
    w12 = w1 + thd[:, 1:2] * e2  # of the frame Rz Ry
    alpha = (thdd[:, :1] * e1 + thdd[:, 1:2] * e2 + thdd[:, 2:3] * e3
             + thd[:, 1:2] * np.cross(w1, e2) + thd[:, 2:3] * np.cross(w12, e3))
    return {"R": R, "p": p, "v": v, "a": a, "w": w, "alpha": alpha}


def exact_wrench(motion: dict, P_o: np.ndarray, gravity=GRAVITY) -> np.ndarray:
    """F_o (N, 6) = Y_o(R, ω, ẋ, ẍ) P_o along the motion (eqs. 7, 18)."""
    out = np.empty((motion["v"].shape[0], 6))
    for n in range(out.shape[0]):
        xdot = np.r_[motion["v"][n], motion["w"][n]]
        xddot = np.r_[motion["a"][n], motion["alpha"][n]]
        out[n] = load_regressor(motion["R"][n], motion["w"][n], xdot, xddot, gravity) @ P_o
    return out


def quaternions(R: np.ndarray) -> np.ndarray:
    from coop_drake.geometry.rotation import rotation_matrix_to_quaternion

    return rotation_matrix_to_quaternion(R)


def write_log(path, *, duration: float = 8.0, period: float = 0.005, P_o=BOX, noise=(0.0, 0.0), bias=None,
              seed: int = 0, rotate: bool = True, translate: bool = True, scenario: str = "two_iiwa_box",
              change: tuple[float, float] | None = None, arm_state=None, load_pose=None, hardware: bool = False,
              signals: tuple[str, ...] = ("load_state", "measured_wrenches", "object_wrench")) -> None:
    """Writes a ``log.npz`` of the analytic motion carrying ``P_o``: ``load_state``, the two arms'
    ``measured_wrenches`` (F_e = G⁺ F_o: each arm carries half, with ``noise`` [N, N·m] std and
    ``bias`` (6,) on arm 0) and ``object_wrench`` (the exact F_o), and ``P_o`` as its truth.
    ``change = (time, factor)``: the load's mass and inertia scaled by ``factor`` from ``time``
    on, recorded in the log's events as a simulation's payload change is. ``arm_state``: the
    row the (constant) ``arm_state`` signal holds (default 28 zeros); ``load_pose``: (R, p) of a
    load held still there (the motion is then that hold). ``hardware``: marked as a hardware
    loop's log (``wrench_measured_at_start``: every sample counts, and ``identify`` takes its
    wrenches to keep the tools' inertial forces); else, as a simulation's, its first sample is
    skipped."""
    from coop_drake.app.output.log import Signal, SimulationLog
    from coop_drake.geometry.grasp import grasp_matrix, grasp_pinv

    t = np.arange(0.0, duration + 0.5 * period, period)
    m = analytic_motion(t, rotate=rotate, translate=translate)
    if load_pose is not None:
        m = analytic_motion(t, rotate=False, translate=False)
        m["R"][:] = load_pose[0]
        m["p"][:] = load_pose[1]
    F_o = exact_wrench(m, np.asarray(P_o, float))
    events = []
    if change is not None:
        after = t >= change[0]
        F_o[after] = exact_wrench({k: x[after] for k, x in m.items()}, change[1] * np.asarray(P_o, float))
        events.append(f"t = {change[0]:.4f} s: payload mass x{change[1]:g} ({P_o[0]:.4g} kg -> "
                      f"{P_o[0] * change[1]:.4g} kg)")
    F_e = np.empty((t.size, 12))
    for n in range(t.size):
        r = m["R"][n] @ BOX_GRASPS.T
        G = grasp_matrix(r.T)
        F_e[n] = grasp_pinv(G) @ F_o[n]
    rng = np.random.default_rng(seed)
    F_e += np.repeat(np.tile([[noise[0]] * 3 + [noise[1]] * 3], (1, 2)), t.size, axis=0) * rng.normal(size=F_e.shape)
    if bias is not None:
        F_e[:, :6] += np.asarray(bias, float)
    arm_row = np.zeros(28) if arm_state is None else np.asarray(arm_state, float)
    q = quaternions(m["R"])
    state = np.concatenate((q, m["p"], m["w"], m["v"]), axis=1)
    all_signals = {
        "load_state": Signal(t, state, "quaternion,m,rad/s,m/s", [f"s{i}" for i in range(13)]),
        "measured_wrenches": Signal(t, F_e, "N,N*m", [f"f{i}" for i in range(12)]),
        "object_wrench": Signal(t, F_o, "N,N*m", ["fx", "fy", "fz", "tx", "ty", "tz"]),
        "arm_state": Signal(t, np.tile(arm_row, (t.size, 1)), "rad,rad/s", [f"q{i}" for i in range(arm_row.size)]),
    }
    log = SimulationLog(signals={k: all_signals[k] for k in signals}, scenario_name=scenario,
                        true_robot_parameters=np.zeros(0), true_load_parameters=np.asarray(P_o, float),
                        arm_names=["left", "right"], dofs=[7, 7], end_time=float(t[-1]), events=events,
                        wrench_measured_at_start=hardware)
    log.save_npz(path)
