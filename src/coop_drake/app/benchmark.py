"""Performance benchmark of the controller and the closed loop (issue: performance).

Everything is measured side by side in one run, as medians of repeated calls, so the
ratios are meaningful on a shared, noisy machine; absolute times are not asserted
anywhere (see ``benchmarks/bench_controller.py`` and ``coop-drake bench``).
"""

from __future__ import annotations

import copy
import math
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from coop_drake.config.model_files import DEFAULT_SCENARIO

#: The scenario of each arm count; 5 to 8 arms are :func:`ring_scenario` (four_iiwa_plate's ring).
SCENARIOS_BY_ARMS = {1: DEFAULT_SCENARIO, 2: DEFAULT_SCENARIO, 3: "three_iiwa_plate", 4: "four_iiwa_plate"}
ARM_COUNTS = (1, 2, 3, 4, 5, 6, 7, 8)


def _timings_us(fn, repeats: int, warmup: int = 20) -> np.ndarray:
    """The wall time of each of ``repeats`` calls of ``fn`` (µs), after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    return 1e6 * samples


def _median_us(fn, repeats: int, warmup: int = 20) -> float:
    return float(np.median(_timings_us(fn, repeats, warmup)))


def ring_scenario(k: int):
    """``k`` iiwa14 on four_iiwa_plate's circle (bases at radius 0.70 m facing the 4 kg
    plate's centre, each grasping the rim), at angles 2πi/k; for k = 4 the shipped
    scenario's geometry."""
    import yaml

    from coop_drake.config.scenario import load_scenario, scenario_path

    data = yaml.safe_load(pathlib.Path(scenario_path("four_iiwa_plate")).read_text(encoding="utf-8"))
    template = data["arms"][0]
    arms = []
    for i in range(k):
        theta = 2.0 * math.pi * i / k
        c, s = math.cos(theta), math.sin(theta)
        arm = copy.deepcopy(template)
        arm["name"] = f"arm_{i + 1}"
        arm["base_pose"] = {"xyz": [-0.70 * c, -0.70 * s, 0.0], "rpy_deg": [0.0, 0.0, math.degrees(theta)]}
        arm["grasp_pose"] = {"xyz": [-0.25 * c, -0.25 * s, 0.0], "rpy_deg": [0.0, 90.0, math.degrees(theta)]}
        arms.append(arm)
    data.update(name=f"ring_{k}_iiwa_plate", description=f"{k} iiwa14 around the 4 kg plate", arms=arms)
    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / f"ring_{k}_iiwa_plate.yaml"
        path.write_text(yaml.safe_dump(data), encoding="utf-8")
        return load_scenario(path)


def _scenario_with_arms(k: int):
    from coop_drake.config.scenario import load_scenario

    if k not in SCENARIOS_BY_ARMS:
        return ring_scenario(k)
    sc = load_scenario(SCENARIOS_BY_ARMS[k])
    if k == 1:  # one arm of the default scenario holding the box alone
        sc = copy.deepcopy(sc)
        sc.name = "one_iiwa_box"
        sc.arms = sc.arms[:1]
        sc.controller.internal_force = []
    return sc


def controller_evaluation(sim, repeats: int = 300) -> dict:
    """Median time of one full controller evaluation (actuation + state derivatives at
    one context, both halves of the law recomputed) with the compiled law and with the
    numpy reference, and the compiled law's stages."""
    from coop_drake.dynamics import compiled_chain as kernels
    from coop_drake.law import law_kernels
    from coop_drake.law.compiled_law import CompiledControlLaw
    from coop_drake.law.reference_law import NumpyControlLaw

    ctl = sim.controller
    simulator = sim.create_simulator()
    root = simulator.get_mutable_context()
    c = ctl.GetMyMutableContextFromRoot(root)
    arm_state = ctl.get_arm_state_input_port()
    x0 = arm_state.Eval(c).copy()
    rng = np.random.default_rng(0)
    x = x0 + np.concatenate((rng.normal(0, 1e-3, ctl.n), rng.normal(0, 0.1, ctl.n)))
    arm_state.FixValue(c, x)
    actuation = ctl.get_actuation_output_port()
    state = [0]

    def full():
        state[0] += 1
        x[0] = x0[0] + 1e-9 * (state[0] % 7)  # a new measured state: nothing is cached
        arm_state.FixValue(c, x)
        actuation.Eval(c)
        ctl.EvalTimeDerivatives(c)

    n = ctl.n
    q, qd = x[:n].copy(), x[n:].copy()
    xc = ctl.estimator_state(c)
    desired = ctl.get_desired_load_state_input_port().Eval(c).copy()
    sl = ctl.state_slices()
    P_r, P_o, int_e_f = xc[sl["P_r"]], xc[sl["P_o"]], xc[sl["int_e_f"]]
    compiled = ctl.law if isinstance(ctl.law, CompiledControlLaw) else ctl.make_engine(CompiledControlLaw)
    A = compiled.arms
    meas = compiled.measure(q, qd)
    kin = (meas.R_bodies, meas.p_bodies, meas.S, meas.Sdot, meas.V)
    v = rng.normal(0, 0.1, n)
    law = ctl.law
    step_samples = _timings_us(full, repeats)
    evaluation = float(np.median(step_samples))
    ctl.law = ctl.make_engine(NumpyControlLaw)
    try:
        reference = _median_us(full, repeats)
    finally:
        ctl.law = law
    measure = _median_us(lambda: compiled.measure(q, qd), repeats)
    evaluate = _median_us(lambda: compiled.evaluate(meas, 0.5, desired, P_r, P_o, int_e_f), repeats)
    kinematics = _median_us(
        lambda: kernels.forward_kinematics(q, qd, A.nbody, A.parent, A.jtype, A.axis, A.X_PF, A.X_MC, A.qidx),
        repeats)
    stages = {
        "kinematics (poses, S, dS/dt, body twists)": kinematics,
        "Jacobians, pseudo-inverses, null space, G+ (state-only half minus kinematics)": measure - kinematics,
        "state-only half (kinematics, Jacobians, pseudo-inverses, null space, G+), with its Python call": measure,
        "robot regressor products (Y_r P_r, Y_r^T rho)": _median_us(
            lambda: kernels.regressor_products(A.nbody, A.parent, A.qidx, A.pofs, A.joint_params, *kin, qd, v, v,
                                               P_r, v, A.gravity),
            repeats),
        "load reference (e, v_o, dv_o)": _median_us(
            lambda: law_kernels._load_reference(meas.R_load, meas.p_load, meas.xdot, desired, 1.0), repeats),
        "time-dependent half (eqs. 33-47, incl. regressors and load terms), with its Python call": evaluate,
        "the rest: Drake framework (ports, cache entries, LeafSystem callbacks), input checks, e_f (eq. 16)": (
            evaluation - measure - evaluate),
    }
    return {"controller_evaluation_us": evaluation, "numpy_reference_us": reference, "stages_us": stages,
            "step_p99_us": float(np.percentile(step_samples, 99)), "samples": int(step_samples.size)}


def drake_dynamics_reference_us(sim, repeats: int = 300) -> float:
    """One CalcMassMatrix + CalcBiasTerm + CalcGravityGeneralizedForces on one arm plant."""
    plant = sim.cooperative_plant.arm_plants[0]
    ctx = plant.CreateDefaultContext()
    q = np.linspace(0.1, 0.7, plant.num_positions())
    qd = np.linspace(-0.3, 0.3, plant.num_velocities())
    i = [0]

    def call():
        i[0] += 1
        q[0] = 0.1 + 1e-9 * (i[0] % 5)
        plant.SetPositionsAndVelocities(ctx, np.concatenate((q, qd)))
        plant.CalcMassMatrix(ctx)
        plant.CalcBiasTerm(ctx)
        plant.CalcGravityGeneralizedForces(ctx)

    return _median_us(call, repeats)


def regressor_per_arm_us(sim, repeats: int = 300) -> dict:
    """One arm's kinematics + Y_r P̂ and Y_rᵀ s: compiled, and the numpy reference."""
    from coop_drake.dynamics.arm_chain import ArmSet
    from coop_drake.dynamics.compiled_chain import CompiledArmSet

    arm = ArmSet([sim.controller.arm_set.chains[0]])
    fast = CompiledArmSet(arm)
    n = arm.n
    rng = np.random.default_rng(1)
    q, qd, v, a, s = (rng.normal(0, 0.5, n) for _ in range(5))
    P = rng.normal(0, 1, arm.n_params)
    return {
        "compiled": _median_us(lambda: fast.dynamics_products(q, qd, v, a, P, s), repeats),
        "numpy": _median_us(lambda: arm.kinematics(q, qd).dynamics_products(v, a, P, s), repeats),
    }


def _plant_only_wall(sim, duration: float, torques=None) -> float:
    """Wall time of the scenario's plant alone, driven by a constant (zero) torque source,
    or, with ``torques = (times, values (N, n))``, by those stacked arm torques held over
    each step (a zero-order hold: the closed loop's own torques replayed open loop)."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts
    from coop_drake.plant.initial_configuration import set_initial_configuration

    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, sim.scenario)
    plant = handle.plant
    if torques is None:
        u = builder.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuated_dofs())))
        builder.Connect(u.get_output_port(), plant.get_actuation_input_port())
    else:
        times, values = torques
        _, arm_torques = AddStackedArmPorts(builder, handle)
        u = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, np.asarray(values).T)))
        builder.Connect(u.get_output_port(), arm_torques.get_arm_torques_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="explicit_euler", max_step_size=sim.scenario.time_step,
                                         target_realtime_rate=0.0, publish_every_time_step=False), simulator)
    set_initial_configuration(handle, plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()),
                              sim.initial_configuration)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - t0


def _closed_loop_torques(sim, duration: float):
    """(times, τ (N, n)) of the closed loop at every plant step (a run logged at the plant step)."""
    from coop_drake.app.simulation import build_simulation, run_simulation

    log = run_simulation(build_simulation(sim.scenario, log_period=sim.scenario.time_step), duration,
                         handle_signals=False)
    signal = log["actuation"]
    times = np.append(signal.times, signal.times[-1] + sim.scenario.time_step)
    return times, np.vstack((signal.values, signal.values[-1:]))


def closed_loop(sim, duration: float, repeats: int = 3) -> dict:
    """Wall time of the full closed loop and of the same plant driven by constant torques.

    The two are run alternately ``repeats`` times (a fresh diagram each time, after one
    short warm-up run), so that a slow spell of the shared machine hits both; the
    headline ratio is that of the fastest runs (the least disturbed ones), the ratio of
    the medians is reported beside it. A third run of the plant alone replays the
    closed loop's own torques (recorded at every step, held over each step): the same
    plant work as in the closed loop (SAP iterates more on a loaded grasp than on arms
    given zero torque), so the ratio to it is the cost of everything but the plant.
    """
    from coop_drake.app.simulation import build_simulation, run_simulation

    run_simulation(build_simulation(sim.scenario), min(duration, 0.05))  # warm-up
    torques = _closed_loop_torques(sim, duration)
    closed, plant, replay, evals, status = [], [], [], None, None
    for i in range(max(1, int(repeats))):
        s = sim if i == 0 else build_simulation(sim.scenario)
        counts0 = dict(s.controller.evaluation_counts)
        log = run_simulation(s, duration)
        closed.append(log.wall_time)
        status = log.status if status in (None, "completed") else status
        if evals is None:
            steps = round(log.end_time / s.scenario.time_step)
            evals = {k: (s.controller.evaluation_counts[k] - counts0[k]) / steps for k in counts0}
        plant.append(_plant_only_wall(s, duration))
        replay.append(_plant_only_wall(s, duration, torques))
    best_closed, best_plant = min(closed), min(plant)
    return {
        "duration_s": duration,
        "repeats": len(closed),
        "closed_loop_wall_s": best_closed,
        "plant_only_wall_s": best_plant,
        "closed_loop_over_plant_only": best_closed / best_plant,
        "closed_loop_over_plant_only_of_medians": statistics.median(closed) / statistics.median(plant),
        "closed_loop_wall_s_all": closed,
        "plant_only_wall_s_all": plant,
        "plant_replaying_closed_loop_torques_wall_s": min(replay),
        "closed_loop_over_plant_replaying_its_torques": best_closed / min(replay),
        "closed_loop_over_plant_replaying_its_torques_of_medians": (statistics.median(closed)
                                                                    / statistics.median(replay)),
        "closed_loop_real_time_factor": duration / best_closed,
        "plant_only_real_time_factor": duration / best_plant,
        "status": status,
        "controller_evaluations_per_plant_step": evals,
    }


def step_check_cost(sim, duration: float, repeats: int = 3) -> dict:
    """Wall time per plant step of the divergence checks (:class:`~coop_drake.app.step_checks.StepMonitor`,
    default bounds): the time inside the monitor's call at each step of a real run
    (median and p99; its torque evaluation excluded, the next step needs it anyway), and
    the difference of whole runs stepped by a bare ``Simulator`` with and without the
    monitor, alternated ``repeats`` times (fresh diagrams; fastest and median)."""
    from coop_drake.app.simulation import build_simulation, default_torque_bound
    from coop_drake.app.step_checks import StepMonitor

    inside = []

    def run(checked: bool) -> float:
        s = build_simulation(sim.scenario)
        simulator = s.create_simulator()
        if checked:
            monitor = StepMonitor(s, simulator.get_mutable_context(), torque_bound=default_torque_bound(s),
                                  max_grasp_drift=1e-3)
            actuation = s.controller.get_actuation_output_port()
            controller_context = s.controller.GetMyContextFromRoot(simulator.get_context())

            def timed(root):
                actuation.Eval(controller_context)  # the torque the next step uses: not the checks' cost
                t0 = time.perf_counter()
                status = monitor(root)
                inside.append(time.perf_counter() - t0)
                return status

            simulator.set_monitor(timed)
        simulator.Initialize()
        t0 = time.perf_counter()
        simulator.AdvanceTo(duration)
        return time.perf_counter() - t0

    run(True)  # warm-up
    inside.clear()
    with_checks, without = [], []
    for _ in range(max(1, int(repeats))):
        without.append(run(False))
        with_checks.append(run(True))
    steps = round(duration / sim.scenario.time_step)
    return {
        "us_per_step_inside_the_monitor": 1e6 * float(np.median(inside)),
        "us_per_step_inside_the_monitor_p99": 1e6 * float(np.percentile(inside, 99)),
        "us_per_step": 1e6 * (min(with_checks) - min(without)) / steps,
        "us_per_step_of_medians": 1e6 * (statistics.median(with_checks) - statistics.median(without)) / steps,
    }


def logging_cost(sim, duration: float, repeats: int = 3) -> dict:
    """Wall time and bytes of the log per simulated second, every signal at the log period:
    ``run_simulation`` keeping the log in memory (the library's default) and streaming it
    to a folder (as ``coop-drake simulate`` does), each against the same run whose loggers
    sample only at the start and the end (log period = duration); the three are
    alternated ``repeats`` times (fastest and medians compared)."""
    from coop_drake.app.simulation import build_simulation, logged_columns, run_simulation

    def wall(log_period: float, stream=None) -> float:
        return run_simulation(build_simulation(sim.scenario, log_period=log_period), duration, stream=stream,
                              handle_signals=False).wall_time

    unlogged, in_memory, streamed, size = [], [], [], 0
    with tempfile.TemporaryDirectory() as folder:
        for i in range(max(1, int(repeats))):
            unlogged.append(wall(duration))
            in_memory.append(wall(sim.log_period))
            stream = pathlib.Path(folder) / f"run{i}"
            streamed.append(wall(sim.log_period, stream))
            size = sum(p.stat().st_size for p in stream.rglob("*") if p.is_file())

    def per_simulated_second(runs: list, of) -> float:
        return (of(runs) - of(unlogged)) / duration

    return {
        "log_period_s": sim.log_period,
        "columns": logged_columns(sim),
        "wall_s_per_simulated_s": per_simulated_second(in_memory, min),
        "wall_s_per_simulated_s_of_medians": per_simulated_second(in_memory, statistics.median),
        "streamed_wall_s_per_simulated_s": per_simulated_second(streamed, min),
        "streamed_wall_s_per_simulated_s_of_medians": per_simulated_second(streamed, statistics.median),
        "fraction_of_streamed_run": (min(streamed) - min(unlogged)) / min(streamed),
        "bytes_per_simulated_s": size / duration,
    }


def first_run_compile_overhead(scenario: str = DEFAULT_SCENARIO, duration: float = 0.5) -> dict:
    """The wall time of ``coop-drake simulate <scenario> --duration <duration>`` with an empty
    kernel cache (a fresh ``COOP_DRAKE_CACHE_DIR``, as after an install), then again with the
    cache it filled; the first-run overhead is their difference. The first run takes the
    kernels compiled at install when the package carries them
    (:func:`coop_drake.numerics.kernel_cache.seed_from_shipped`); one more run on another
    empty cache with ``COOP_DRAKE_PRECOMPILED=0`` measures what compiling them at first use
    would cost (``compile_at_first_use_s``). Whether each announced a compile on stderr is
    reported too."""
    from coop_drake.numerics.kernel_cache import CACHE_ENV_VAR, PRECOMPILED_ENV_VAR

    runs = []
    with tempfile.TemporaryDirectory() as folder:
        for i, (cache, precompiled) in enumerate((("cache", "1"), ("cache", "1"), ("cache_unseeded", "0"))):
            env = {**os.environ, CACHE_ENV_VAR: str(pathlib.Path(folder) / cache), PRECOMPILED_ENV_VAR: precompiled}
            command = [sys.executable, "-m", "coop_drake.app.cli", "simulate", scenario, "--duration", str(duration),
                       "--quiet", "--output", str(pathlib.Path(folder) / f"out{i}")]
            t0 = time.perf_counter()
            result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
            runs.append((time.perf_counter() - t0, result))
    (first, r1), (second, r2), (compiling, r3) = runs
    return {
        "first_run_s": first,
        "second_run_s": second,
        "compile_overhead_s": first - second,
        "compile_notice_on_stderr": "compiling the numba kernels" in r1.stderr,
        "compile_at_first_use_s": compiling,
        "compile_at_first_use_overhead_s": compiling - second,
        "compile_at_first_use_notice_on_stderr": "compiling the numba kernels" in r3.stderr,
        "exit_codes": [r1.returncode, r2.returncode, r3.returncode],
    }


#: Simulated time of the benchmark's closed-loop runs (s), unless told otherwise.
BENCHMARK_DURATION = 2.0


#: The most repetitions of a timed call: at the controller's ~50 µs an evaluation, 10^5 repeats
#: take 5 s per timed function (the benchmark times some ten of them).
MAX_REPEATS = 100_000
#: The most closed-loop runs of each kind (each a ``--duration`` simulation).
MAX_LOOP_REPEATS = 100


def run_benchmark(duration: float | None = None, repeats: int = 300, arms=ARM_COUNTS, loop_repeats: int = 3,
                  compile_overhead: bool = True, lcm: bool = False) -> dict:
    """All figures of the performance issues in one JSON-serialisable dict (keys: docs/performance.md,
    Performance). ``compile_overhead`` False skips the two subprocess runs with a fresh
    kernel cache (about 30 s); with ``lcm``, also a loopback run of ``hardware-sim`` and
    ``control`` (``lcm_loopback``). ``duration``: the closed-loop runs' simulated time (s),
    default :data:`BENCHMARK_DURATION`."""
    from coop_drake.app.logged_signals import check_log_fits_in_memory
    from coop_drake.app.simulation import build_simulation

    duration = BENCHMARK_DURATION if duration is None else duration
    for name, value, most in (("repeats", repeats, MAX_REPEATS), ("loop_repeats", loop_repeats, MAX_LOOP_REPEATS)):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 < value <= most:
            raise ValueError(f"{name} must be an integer from 1 to {most}, got {value!r}")

    # the closed-loop torques are logged at every plant step (_closed_loop_torques): refused here, not minutes in
    first = _scenario_with_arms(2 if 2 in arms else arms[0])
    check_log_fits_in_memory(build_simulation(first, log_period=first.time_step), duration)
    sims = {k: build_simulation(_scenario_with_arms(k)) for k in arms}
    base = sims.get(2) or next(iter(sims.values()))
    controller_evaluation(base, repeats)  # warm-up: the first timings of a process run slow
    evals = {k: controller_evaluation(s, repeats) for k, s in sims.items()}
    ref = drake_dynamics_reference_us(base, repeats)
    reg = regressor_per_arm_us(base, repeats)
    result = {
        "scenario": base.scenario.name,
        "controller_evaluation_us": evals[2]["controller_evaluation_us"] if 2 in evals else None,
        "controller_evaluation_numpy_reference_us": evals[2]["numpy_reference_us"] if 2 in evals else None,
        "controller_stages_us": evals[2]["stages_us"] if 2 in evals else None,
        "controller_evaluation_us_by_arms": {str(k): v["controller_evaluation_us"] for k, v in evals.items()},
        "four_over_two_arms": (evals[4]["controller_evaluation_us"] / evals[2]["controller_evaluation_us"])
        if 4 in evals and 2 in evals else None,
        "eight_over_two_arms": (evals[8]["controller_evaluation_us"] / evals[2]["controller_evaluation_us"])
        if 8 in evals and 2 in evals else None,
        "controller_step_p99_us": evals[2]["step_p99_us"] if 2 in evals else None,
        "controller_step_p99_us_by_arms": {str(k): v["step_p99_us"] for k, v in evals.items()},
        "regressor_per_arm_us": reg["compiled"],
        "regressor_per_arm_numpy_reference_us": reg["numpy"],
        "drake_mass_bias_gravity_us": ref,
        "regressor_over_drake_dynamics": reg["compiled"] / ref,
        "closed_loop": closed_loop(base, duration, loop_repeats),
        "closed_loop_four_iiwa_plate": closed_loop(sims[4], duration, loop_repeats) if 4 in sims else None,
        "step_checks": step_check_cost(base, duration, loop_repeats),
        "machine_load_average_1_min": os.getloadavg()[0],
        "logging": logging_cost(base, duration, max(5, 2 * loop_repeats)),  # a small difference: more runs
        "first_run": first_run_compile_overhead() if compile_overhead else None,
        "integrator": "explicit_euler at max_step_size = plant time step",
        "integrator_why": (
            "the plant is discrete (SAP, needed for the weld constraints) and steps itself; the controller's "
            "continuous state [P_r; P_o; int e_f] is non-stiff at the plant rate and is integrated once per "
            "step. The simulator evaluates the state derivative right after the plant step and the actuation "
            "at the start of the next one, so the time-dependent half of the law runs twice per step and the "
            "state-only half (cached on arm_state) once."
        ),
    }
    if lcm:
        from coop_drake.app.hardware.bench import LOOPBACK_DURATION, lcm_loopback_benchmarks

        result["lcm_loopback"] = lcm_loopback_benchmarks(duration=max(duration, LOOPBACK_DURATION))
    return result
