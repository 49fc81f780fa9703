"""Benchmark of the batched robot regressor products (issue 3).

Prints ONE JSON object with median times (microseconds per call, all measured in this
run) of:

* ``compiled_us``: one iiwa14 ``CompiledArmSet.dynamics_products`` (kinematics included),
  the path the controller uses;
* ``numpy_us``: the same with the numpy reference ``ArmSet.kinematics`` +
  ``ArmSetState.dynamics_products``;
* ``autodiff_us``: the AutoDiff reference regressor (``autodiff_regressor``);
* ``drake_us``: one ``SetPositionsAndVelocities`` + ``CalcMassMatrix`` + ``CalcBiasTerm``
  + ``CalcGravityGeneralizedForces`` call set on the same continuous plant;
* the ratios, and ``compiled_us`` / ``numpy_us`` for 1-4 arms (alternating iiwa14 / gantry7);
* ``per_function_us``: the controller's small hot-path kernels (median of 2000 single
  calls each, in blocks interleaved across kernels in one run), with ``two_arm_total_us`` (kinematics + fused
  point Jacobian/derivative + dynamics products, two iiwa14) and
  ``four_over_two_arms`` (the same for four arms, as a ratio);
* ``load_regressor_over_reference``: fast ``load_regressor`` / matrix-form reference.

Run: ``python benchmarks/bench_regressor.py``.
"""

import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from pydrake.math import RigidTransform, RollPitchYaw  # noqa: E402
from pydrake.multibody.parsing import Parser  # noqa: E402
from pydrake.multibody.plant import MultibodyPlant  # noqa: E402

from coop_drake.dynamics import load_regressor, redundancy  # noqa: E402
from coop_drake.dynamics.arm_chain import ArmSet  # noqa: E402
from coop_drake.dynamics.compiled_chain import CompiledArmSet  # noqa: E402
from coop_drake.geometry import grasp, rotation  # noqa: E402
from coop_drake.plant.arm_model import arm_chain_from_plant  # noqa: E402
from coop_drake.plant.drake_reference import autodiff_regressor  # noqa: E402

BASES = {"iiwa14": "iiwa_link_0", "gantry7": "gantry_base"}


def build(names):
    plant = MultibodyPlant(0.0)
    mis = []
    for i, name in enumerate(names):
        mi = Parser(plant, f"arm{i}").AddModels(str(ROOT / "models" / f"{name}.sdf"))[0]
        X = RigidTransform(RollPitchYaw(0, 0, 0.7 * i), [1.5 * i, 0.3 * i, 0.0])
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASES[name], mi), X)
        mis.append(mi)
    plant.Finalize()
    return plant, mis


def median_us(fn, reps, blocks):
    fn()
    per = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        per.append((time.perf_counter() - t0) / reps * 1e6)
    return float(np.median(per))


def single_call_us(fns, n=2000, rounds=10):
    """Median single-call times (us): ``rounds`` blocks of ``n / rounds`` consecutive
    calls per callable, blocks interleaved across callables (drift affects all alike)."""
    for f in fns.values():
        for _ in range(200):
            f()
    times = {name: [] for name in fns}
    pc = time.perf_counter
    for _ in range(rounds):
        for name, f in fns.items():
            t = times[name]
            for _ in range(n // rounds):
                t0 = pc()
                f()
                t.append(pc() - t0)
    return {name: float(np.median(t) * 1e6) for name, t in times.items()}


def kernels(rng):
    R = rotation.rotation_exp(rng.normal(size=3))
    w, phi, = rng.normal(size=(2, 3))
    v_o, a_o = rng.normal(size=(2, 6))
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    r = rng.normal(size=(2, 3))
    G = grasp.grasp_matrix(r)
    J, Jd = rng.normal(size=(2, 2, 6, 7))
    A = J @ J.swapaxes(-1, -2)
    Jp = redundancy.pinv_right(J)
    fns = {
        "load_regressor": lambda: load_regressor.load_regressor(R, w, v_o, a_o),
        "load_regressor_reference": lambda: load_regressor.load_regressor_reference(R, w, v_o, a_o),
        "left_jacobian_inverse": lambda: rotation.left_jacobian_inverse(phi, validate=False),
        "quaternion_to_rotation_matrix": lambda: rotation.quaternion_to_rotation_matrix(
            quat, validate=False),
        "rotation_log": lambda: rotation.rotation_log(R, validate=False),
        "cross": lambda: rotation.cross(w, phi),
        "grasp_matrix": lambda: grasp.grasp_matrix(r),
        "grasp_pinv": lambda: grasp.grasp_pinv(G, validate=False),
        "jacobian_condition": lambda: redundancy.jacobian_condition(J),
        "jacobian_condition_with_A": lambda: redundancy.jacobian_condition(J, A),
        "pinv_right": lambda: redundancy.pinv_right(J),
        "pinv_right_dot": lambda: redundancy.pinv_right_dot(J, Jd, Jp),
        "pinv_right_and_dot": lambda: redundancy.pinv_right_and_dot(J, Jd),
        "pinv_right_and_dot_with_condition": lambda: redundancy.pinv_right_and_dot(
            J, Jd, with_condition=True),
    }
    arm_fns = {}
    for k in (2, 4):
        pk, mis = build(["iiwa14"] * k)
        ak = ArmSet([arm_chain_from_plant(pk, m) for m in mis])
        qk, uk, vk, ack, sk = rng.normal(size=(5, ak.n))
        Pk = rng.normal(size=ak.n_params)
        st = ak.kinematics(qk, uk)
        p = st.p_tool.copy()

        def total(ak=ak, qk=qk, uk=uk, vk=vk, ack=ack, sk=sk, Pk=Pk, p=p):
            s2 = ak.kinematics(qk, uk)
            s2.point_jacobian_and_dot(p)
            s2.dynamics_products(vk, ack, Pk, sk)

        arm_fns[f"arms{k}_total"] = total
        if k == 2:
            fns["ArmSet.kinematics"] = lambda ak=ak, qk=qk, uk=uk: ak.kinematics(qk, uk)
            fns["point_jacobian"] = lambda st=st, p=p: st.point_jacobian(p)
            fns["point_jacobian_dot"] = lambda st=st, p=p: st.point_jacobian_dot(p)
            fns["point_jacobian_and_dot"] = lambda st=st, p=p: st.point_jacobian_and_dot(p)
            fns["dynamics_products"] = lambda st=st, vk=vk, ack=ack, Pk=Pk, sk=sk: \
                st.dynamics_products(vk, ack, Pk, sk)
    out = single_call_us(fns)
    tot = single_call_us(arm_fns)
    return out, tot


def main():
    rng = np.random.default_rng(0)
    plant, (mi,) = build(["iiwa14"])
    ctx = plant.CreateDefaultContext()
    chain = arm_chain_from_plant(plant, mi)
    arms = ArmSet([chain])
    q, u, v, a, s = rng.normal(size=(5, 7))
    P = rng.normal(size=arms.n_params)
    x = np.r_[q, u]

    compiled_arms = CompiledArmSet(arms)

    def compiled():
        compiled_arms.dynamics_products(q, u, v, a, P, s)

    def numpy_path():
        st = arms.kinematics(q, u)
        st.dynamics_products(v, a, P, s)

    def drake():
        plant.SetPositionsAndVelocities(ctx, x)
        plant.CalcMassMatrix(ctx)
        plant.CalcBiasTerm(ctx)
        plant.CalcGravityGeneralizedForces(ctx)

    def ad():
        autodiff_regressor(plant, ctx, q, u, v, a)

    out = {}
    # Interleave the measurements so that machine-load drifts affect all alike.
    c1, f1, d1 = [], [], []
    for _ in range(5):
        c1.append(median_us(compiled, 200, 10))
        f1.append(median_us(numpy_path, 200, 10))
        d1.append(median_us(drake, 200, 10))
    out["compiled_us"] = float(np.median(c1))
    out["numpy_us"] = float(np.median(f1))
    out["drake_us"] = float(np.median(d1))
    out["autodiff_us"] = median_us(ad, 5, 10)
    out["compiled_over_drake"] = out["compiled_us"] / out["drake_us"]
    out["numpy_over_drake"] = out["numpy_us"] / out["drake_us"]
    out["autodiff_over_compiled"] = out["autodiff_us"] / out["compiled_us"]
    names = ["iiwa14", "gantry7", "iiwa14", "gantry7"]
    multi, multi_c = {}, {}
    for k in range(1, 5):
        pk, mis = build(names[:k])
        ak = ArmSet([arm_chain_from_plant(pk, m) for m in mis])
        qk, uk, vk, ack, sk = rng.normal(size=(5, ak.n))
        Pk = rng.normal(size=ak.n_params)

        def fk():
            ak.kinematics(qk, uk).dynamics_products(vk, ack, Pk, sk)  # noqa: B023 (timed within this iteration)

        ck = CompiledArmSet(ak)
        multi[str(k)] = median_us(fk, 200, 20)
        multi_c[str(k)] = median_us(lambda: ck.dynamics_products(qk, uk, vk, ack, Pk, sk), 200, 20)  # noqa: B023 (timed now)
    out["compiled_us_by_arms"] = multi_c
    out["numpy_us_by_arms"] = multi
    per, tot = kernels(rng)
    out["per_function_us"] = per
    out["load_regressor_over_reference"] = per["load_regressor"] / per["load_regressor_reference"]
    out["two_arm_total_us"] = tot["arms2_total"]
    out["four_over_two_arms"] = tot["arms4_total"] / tot["arms2_total"]
    out["numpy"] = np.__version__
    print(json.dumps(out))


if __name__ == "__main__":
    main()
