import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from coop_drake.config.trajectory_config import TrajectoryConfig
from coop_drake.errors import TrajectoryConfigError
from coop_drake.geometry.rotation import orientation_error, quaternion_to_rotation_matrix, rotation_exp, rotation_log
from coop_drake.systems.trajectory_source import AddLoadTrajectorySource, DesiredLoadState, LoadTrajectorySource
from coop_drake.trajectories import load_state_layout as layout
from coop_drake.trajectories.load_trajectory import (
    STATE_SIZE,
    Hold,
    Multisine,
    Periodic,
    PointToPoint,
    quintic,
)
from coop_drake.trajectories.sequence import Sequence

R0 = rotation_exp([0.2, -0.4, 0.3])
RG = rotation_exp([-1.0, 0.8, 2.0])


def make_trajectories():
    p2p = PointToPoint([0.1, 0.2, 0.3], R0, [0.6, -0.1, 0.5], RG, duration=2.0)
    circ = Periodic([0.5, 0.0, 0.4], R0, amplitude=0.1, period=1.5, shape="circle",
                    plane_axes=([1, 0, 0], [0, 1, 1]), wobble_axis=[1, 1, 0],
                    wobble_amplitude=0.3, wobble_period=0.8, duration=6.0)
    eight = Periodic([0.5, 0.0, 0.4], R0, amplitude=0.2, period=2.0, shape="figure_eight",
                     wobble_amplitude=0.2)
    seq = Sequence([Hold([0.1, 0.2, 0.3], R0, duration=0.5), p2p,
                    PointToPoint([0.6, -0.1, 0.5], RG, [0.5, 0.0, 0.4], R0, duration=1.0),
                    Periodic([0.5, 0.0, 0.4], R0, 0.1, 1.0, duration=3.0)])
    two_turns = PointToPoint([0.1, 0.2, 0.3], R0, [0.2, 0.2, 0.3], None, duration=2.0,
                             rotation_vector=[4 * math.pi, 0.0, 0.0])
    # large rotations (0.5–0.7 rad) so the composed Rx Ry Rz terms of ω and α matter
    multisine = Multisine([0.1, 0.2, 0.3], R0, [0.03, 0.05, 0.02], [0.5, 0.7, 0.6], 2.0,
                          [[1, 5], [2, 7], [3], [1, 4], [2, 6], [3, 5]], ramp_time=1.0, duration=5.0)
    return {"p2p": p2p, "circle": circ, "eight": eight, "seq": seq, "two_turns": two_turns, "multisine": multisine}


TRAJ = make_trajectories()


def test_quintic():
    assert quintic(0.0) == (0.0, 0.0, 0.0)
    assert quintic(1.0) == (1.0, 0.0, 0.0)
    h = 1e-6
    for tau in [0.1, 0.5, 0.77]:
        s, ds, dds = quintic(tau)
        assert abs(ds - (quintic(tau + h)[0] - quintic(tau - h)[0]) / (2 * h)) < 1e-8
        assert abs(dds - (quintic(tau + h)[1] - quintic(tau - h)[1]) / (2 * h)) < 1e-8


@pytest.mark.parametrize("name", list(TRAJ))
def test_derivatives_vs_finite_differences(name):
    traj = TRAJ[name]
    h = 1e-5
    T = traj.duration if math.isfinite(traj.duration) else 5.0
    for t in np.linspace(0.013, T + 0.5, 37):
        s, sp, sm = traj(t), traj(t + h), traj(t - h)
        np.testing.assert_allclose(s.v, (sp.p - sm.p) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(s.a, (sp.v - sm.v) / (2 * h), atol=1e-6)
        # world angular velocity: log(R(t+h) R(t-h)^T) / 2h
        np.testing.assert_allclose(s.omega, rotation_log(sp.R @ sm.R.T) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(s.alpha, (sp.omega - sm.omega) / (2 * h), atol=1e-6)
        assert abs(np.linalg.norm(s.quaternion) - 1.0) < 1e-13
        np.testing.assert_allclose(quaternion_to_rotation_matrix(s.quaternion), s.R)
        # quaternion continuity (no sign flips)
        assert np.linalg.norm(sp.quaternion - sm.quaternion) < 1e-3


def assert_at_rest(s):
    for v in (s.v, s.omega, s.a, s.alpha):
        np.testing.assert_allclose(v, 0, atol=1e-12)


def test_point_to_point_endpoints():
    traj = TRAJ["p2p"]
    for t in (-1.0, 0.0):
        s = traj(t)
        np.testing.assert_allclose(s.p, [0.1, 0.2, 0.3])
        np.testing.assert_allclose(s.R, R0, atol=1e-14)
        assert_at_rest(s)
    for t in (2.0, 7.0):
        s = traj(t)
        np.testing.assert_allclose(s.p, [0.6, -0.1, 0.5], atol=1e-14)
        np.testing.assert_allclose(s.R, RG, atol=1e-13)
        assert_at_rest(s)
    # geodesic: omega direction is constant = phi_goal
    phi = rotation_log(RG @ R0.T)
    w = traj(0.7).omega
    np.testing.assert_allclose(np.cross(w, phi), 0, atol=1e-12)


def test_periodic_starts_and_ends_at_rest():
    traj = TRAJ["circle"]
    s = traj(0.0)
    np.testing.assert_allclose(s.p, [0.5, 0.0, 0.4])
    np.testing.assert_allclose(s.R, R0, atol=1e-14)
    assert_at_rest(s)
    for t in (6.0, 9.0):
        s = traj(t)
        np.testing.assert_allclose(s.p, [0.5, 0.0, 0.4], atol=1e-14)
        np.testing.assert_allclose(s.R, R0, atol=1e-14)
        assert_at_rest(s)
    # after ramp-in: on the circle of radius 0.1 in the plane span(x, (y+z)/sqrt2)
    s = traj(2.0)
    off = s.p - np.array([0.5, 0.0, 0.4])
    assert abs(np.linalg.norm(off) - 0.1) < 1e-12
    assert abs(off @ np.array([0, 1, -1]) / np.sqrt(2)) < 1e-12
    # wobble about a fixed axis
    np.testing.assert_allclose(np.cross(s.omega, [1, 1, 0]), 0, atol=1e-12)
    # figure eight passes through the centre every half period after the ramp
    e = TRAJ["eight"]
    np.testing.assert_allclose(e(3.0).p, [0.5, 0.0, 0.4], atol=1e-12)
    assert_at_rest(e(0.0))


def test_sequence():
    seq = TRAJ["seq"]
    assert seq.duration == pytest.approx(0.5 + 2.0 + 1.0 + 3.0)
    np.testing.assert_allclose(seq(0.3).p, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(seq(2.5).R, RG, atol=1e-13)
    # halfway through the 1 s return move (s(1/2) = 1/2): the midpoint
    np.testing.assert_allclose(seq(3.0).p, 0.5 * (np.array([0.6, -0.1, 0.5]) + [0.5, 0.0, 0.4]),
                               atol=1e-14)
    s_end = seq(10.0)
    np.testing.assert_allclose(s_end.p, [0.5, 0.0, 0.4], atol=1e-13)
    assert_at_rest(s_end)
    with pytest.raises(ValueError, match="starts at"):
        Sequence([Hold([0, 0, 0], np.eye(3), 1.0), Hold([1, 0, 0], np.eye(3))])
    with pytest.raises(ValueError, match="rotation"):
        Sequence([Hold([0, 0, 0], np.eye(3), 1.0), Hold([0, 0, 0], R0)])
    with pytest.raises(ValueError, match="infinite"):
        Sequence([Hold([0, 0, 0], np.eye(3)), Hold([0, 0, 0], np.eye(3))])


def test_constructor_validation():
    with pytest.raises(ValueError, match="duration"):
        PointToPoint([0, 0, 0], R0, [1, 0, 0], RG, duration=0.0)
    with pytest.raises(ValueError, match="p_goal"):
        PointToPoint([0, 0, 0], R0, [1, 0], RG, duration=1.0)
    with pytest.raises(ValueError, match="R0"):
        PointToPoint([0, 0, 0], 2 * np.eye(3), [1, 0, 0], RG, duration=1.0)
    with pytest.raises(ValueError, match="rotation"):
        Hold([0, 0, 0], [1.0, 1.0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        Periodic([0, 0, 0], R0, 0.1, 1.0, shape="square")
    with pytest.raises(ValueError, match="period"):
        Periodic([0, 0, 0], R0, 0.1, -1.0)
    with pytest.raises(ValueError, match="duration"):
        Periodic([0, 0, 0], R0, 0.1, 1.0, duration=1.5)
    with pytest.raises(ValueError, match="parallel"):
        Periodic([0, 0, 0], R0, 0.1, 1.0, plane_axes=([1, 0, 0], [2, 0, 0]))
    Hold([0, 0, 0], [1.0, 0, 0, 0])  # quaternion input accepted


def test_leaf_system_output_matches_pure_evaluation():
    builder = DiagramBuilder()
    traj = TRAJ["seq"]
    src = AddLoadTrajectorySource(builder, traj)
    assert isinstance(src, LoadTrajectorySource)
    assert src.get_name() == "load_trajectory"
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    port = src.get_desired_load_state_output_port()
    assert port.size() == STATE_SIZE
    sub = src.GetMyContextFromRoot(ctx)
    for t in [0.0, 0.77, 2.9, 4.2, 11.0]:
        ctx.SetTime(t)
        y = port.Eval(sub)
        np.testing.assert_array_equal(y, traj.evaluate_vector(t))
        s = traj(t)
        np.testing.assert_allclose(y, s.to_vector())
    with pytest.raises(ValueError, match="trajectory"):
        LoadTrajectorySource("not a trajectory")


def test_the_desired_load_state_layout():
    """One description: 19 numbers in six consecutive parts, the slices, the numba views
    and Drake's namedview agree with it and with LoadState."""
    d = layout.DESIRED_LOAD_STATE
    assert STATE_SIZE == layout.DESIRED_LOAD_STATE_SIZE == d.size() == 19
    parts = (layout.POSITION, layout.QUATERNION, layout.VELOCITY, layout.ANGULAR_VELOCITY, layout.ACCELERATION,
             layout.ANGULAR_ACCELERATION)
    assert parts == tuple(d.slices().values())
    assert [sl.stop - sl.start for sl in parts] == [3, 4, 3, 3, 3, 3]
    assert all(a.stop == b.start for a, b in zip(parts, parts[1:])) and parts[0].start == 0
    x = TRAJ["circle"].evaluate_vector(0.9)
    s = TRAJ["circle"](0.9)
    for sl, value in zip(parts, (s.p, s.quaternion, s.v, s.omega, s.a, s.alpha)):
        np.testing.assert_array_equal(x[sl], value)
    fast = d.numba_views(x)
    for name, sl in zip(d.names, parts):
        np.testing.assert_array_equal(getattr(fast, name), x[sl])
    view = DesiredLoadState(x)
    assert DesiredLoadState.get_fields() == layout.DESIRED_LOAD_STATE_COMPONENTS
    assert len(DesiredLoadState.get_fields()) == 19
    assert (view.position_x, view.quaternion_w, view.velocity_z, view.angular_velocity_x, view.acceleration_y,
            view.angular_acceleration_z) == (s.p[0], s.quaternion[0], s.v[2], s.omega[0], s.a[1], s.alpha[2])
    view.quaternion_x = 5.0  # a view: writes the vector
    assert x[layout.QUATERNION][1] == 5.0


def test_source_names_its_output():
    builder = DiagramBuilder()
    src = AddLoadTrajectorySource(builder, TRAJ["p2p"])
    ctx = src.CreateDefaultContext()
    ctx.SetTime(1.3)
    x_d = src.desired_load_state(ctx)
    assert isinstance(x_d, DesiredLoadState)
    s = TRAJ["p2p"](1.3)
    np.testing.assert_array_equal(x_d[:], s.to_vector())
    assert (x_d.position_y, x_d.quaternion_z, x_d.angular_acceleration_x) == (s.p[1], s.quaternion[3], s.alpha[0])


def _turned_angle(traj, times, axis):
    """The angle of R_d(t) R0^T about ``axis`` (a unit vector), unwrapped over ``times``."""
    e1 = np.cross(axis, [0.3, 0.5, 0.7])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    R_start = traj(times[0]).R
    angles = []
    for t in times:
        u = traj(t).R @ R_start.T @ e1
        angles.append(math.atan2(u @ e2, u @ e1))
    return np.unwrap(angles)


@pytest.mark.parametrize("degrees", [720.0, 270.0, 180.0, -540.0, 1.0])
def test_a_rotation_of_any_angle_is_followed_as_given(degrees):
    """R(s) = exp(s rv) R0 turns by exactly rv: the orientation passes through every angle
    on the way, ends at exp(rv) R0 with zero orientation error, and the angular velocity
    integrates to rv (the geodesic between the endpoints would not turn at all for 720 deg)."""
    axis = np.array([1.0, 0.0, 0.0])
    rv = math.radians(degrees) * axis
    cfg = TrajectoryConfig(kind="point_to_point", displacement=[0.0, 0.0, 0.0], rotation_deg=(np.degrees(rv)).tolist(),
                           move_time=2.0)
    traj = cfg.build([0.0, 0.0, 1.0], R0)
    times = np.linspace(0.0, 2.0, 4001)
    angle = _turned_angle(traj, times, axis)
    s = np.array([quintic(t / 2.0)[0] for t in times])
    np.testing.assert_allclose(angle, s * rv[0], atol=1e-9)  # every angle between 0 and rv, in order
    assert np.all(np.diff(angle) * np.sign(rv[0]) >= -1e-12)
    assert np.max(np.abs(np.diff(angle))) < 0.01  # no jump: the path passes through every angle
    R_goal = rotation_exp(rv) @ R0
    end = traj(2.0)
    np.testing.assert_allclose(orientation_error(end.R, R_goal), 0.0, atol=1e-12)  # phi at the end
    np.testing.assert_allclose(traj(5.0).R, R_goal, atol=1e-12)  # the hold keeps it
    omegas = np.array([traj(t).omega for t in times])
    dt = times[1] - times[0]
    turned = dt * (omegas[1:] + omegas[:-1]).sum(axis=0) / 2  # trapezoid rule
    np.testing.assert_allclose(turned, rv, atol=1e-6 * max(1.0, abs(rv[0])))
    np.testing.assert_allclose(omegas[:, 1:], 0.0, atol=1e-15)  # about x only, omega = sdot rv


def test_two_turns_about_x_would_be_no_turn_as_a_geodesic():
    traj = TRAJ["two_turns"]
    geodesic = PointToPoint([0.1, 0.2, 0.3], R0, [0.2, 0.2, 0.3], traj(2.0).R, duration=2.0)
    assert np.linalg.norm(geodesic.rotation_vector) < 1e-12  # what the old path did
    np.testing.assert_array_equal(traj.rotation_vector, [4 * math.pi, 0.0, 0.0])
    assert abs(traj(1.0).omega[0] - quintic(0.5)[1] / 2.0 * 4 * math.pi) < 1e-12
    # halfway (s = 1/2): one full turn, back at R0
    np.testing.assert_allclose(traj(1.0).R, R0, atol=1e-12)


def test_turns_below_pi_keep_the_geodesic_arithmetic():
    """Below pi the given rotation vector and the geodesic are the same turn: the output is
    the geodesic's, bit for bit (the closed-loop golden runs depend on it)."""
    for rv in ([0.1396, -0.1047, 0.1745], [-1.0, 0.8, 2.0], [0.0, 0.0, 3.1]):
        RG_rv = rotation_exp(rv) @ R0
        old = PointToPoint([0, 0, 0], R0, [0.1, 0, 0], RG_rv, duration=1.5)
        new = PointToPoint([0, 0, 0], R0, [0.1, 0, 0], RG_rv, duration=1.5, rotation_vector=rv)
        for t in np.linspace(-0.1, 1.6, 23):
            np.testing.assert_array_equal(new.evaluate_vector(t), old.evaluate_vector(t))


def test_rotation_vector_arguments_are_checked():
    with pytest.raises(ValueError, match="R_goal or rotation_vector"):
        PointToPoint([0, 0, 0], R0, [1, 0, 0], None, duration=1.0)
    with pytest.raises(ValueError, match=r"R_goal is not exp\(rotation_vector\) R0"):
        PointToPoint([0, 0, 0], R0, [1, 0, 0], RG, duration=1.0, rotation_vector=[4.0, 0, 0])
    with pytest.raises(ValueError, match="rotation_vector"):
        PointToPoint([0, 0, 0], R0, [1, 0, 0], None, duration=1.0, rotation_vector=[1.0, 0])
    with pytest.raises(TrajectoryConfigError, match="rotation_deg"):
        TrajectoryConfig(rotation_deg=[1.0, 2.0]).build([0, 0, 0], R0)


def test_a_large_wobble_is_followed_as_given():
    """The periodic wobble is exp(theta axis) R0 with theta = beta A_w sin(...): any
    amplitude is followed, e.g. 270 deg (no logarithm on the way)."""
    cfg = TrajectoryConfig(kind="periodic", amplitude=0.0, period=2.0, cycles=3.0, wobble_deg=270.0,
                           wobble_axis=[0.0, 0.0, 1.0])
    traj = cfg.build([0.0, 0.0, 1.0], R0)
    times = np.linspace(0.0, 6.0, 6001)
    angle = _turned_angle(traj, times, np.array([0.0, 0.0, 1.0]))
    assert abs(np.max(np.abs(angle)) - math.radians(270.0)) < 1e-4


def test_multisine_starts_and_ends_at_rest_and_moves_all_six_coordinates():
    ms = TRAJ["multisine"]
    for t in (-1.0, 0.0, 5.0, 7.0):
        s = ms(t)
        assert_at_rest(s)
        np.testing.assert_allclose(s.p, [0.1, 0.2, 0.3], atol=1e-15)
        np.testing.assert_allclose(s.R, R0, atol=1e-15)
    samples = np.array([np.concatenate((ms(t).p, rotation_log(ms(t).R @ R0.T))) for t in np.linspace(1.0, 4.0, 61)])
    assert np.all(samples.std(axis=0) > 1e-3)  # every coordinate moves
    assert np.all(np.abs(samples[:, :3] - [0.1, 0.2, 0.3]).max(axis=0) <= np.array([0.03, 0.05, 0.02]) * (1 + 1e-12))


def test_multisine_from_the_config_and_its_errors():
    cfg = TrajectoryConfig(kind="multisine", period=2.0, cycles=3.0, start_delay=0.5)
    assert cfg.motion_time() == 6.5
    traj = cfg.build(np.zeros(3), np.eye(3))
    assert_at_rest(traj(0.5))
    assert_at_rest(traj(6.5))
    assert np.linalg.norm(traj(3.0).v) > 0
    with pytest.raises(TrajectoryConfigError, match=r"harmonics\[2\] must be a non-empty list of positive integers"):
        TrajectoryConfig(kind="multisine", excitation_harmonics=[[1], [2], [0.5], [1], [1], [1]]).build(np.zeros(3),
                                                                                                        np.eye(3))
    with pytest.raises(TrajectoryConfigError, match="one list per coordinate"):
        TrajectoryConfig(kind="multisine", excitation_harmonics=[[1]]).build(np.zeros(3), np.eye(3))
    with pytest.raises(TrajectoryConfigError, match="amplitudes must be >= 0"):
        TrajectoryConfig(kind="multisine", excitation_amplitude=[0.1, -0.1, 0]).build(np.zeros(3), np.eye(3))
    with pytest.raises(TrajectoryConfigError, match="period and cycles must be > 0"):
        TrajectoryConfig(kind="multisine", cycles=0.0).build(np.zeros(3), np.eye(3))
