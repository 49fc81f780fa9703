"""Benchmark of the batched robot regressor products (issue 3).

Prints ONE JSON object with median times (microseconds per call, all measured in this
run) of:

* ``fast_us``: one iiwa14 ``ArmSet.kinematics`` + ``ArmSetState.dynamics_products``;
* ``autodiff_us``: the AutoDiff reference regressor (``autodiff_regressor``);
* ``drake_us``: one ``SetPositionsAndVelocities`` + ``CalcMassMatrix`` + ``CalcBiasTerm``
  + ``CalcGravityGeneralizedForces`` call set on the same continuous plant;
* the ratios, and ``fast_us`` for 1-4 arms (alternating iiwa14 / gantry7).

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

from coop_drake.arm_chain import ArmChain, ArmSet  # noqa: E402
from coop_drake.robot_regressor import autodiff_regressor  # noqa: E402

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


def main():
    rng = np.random.default_rng(0)
    plant, (mi,) = build(["iiwa14"])
    ctx = plant.CreateDefaultContext()
    chain = ArmChain.from_plant(plant, mi)
    arms = ArmSet([chain])
    q, u, v, a, s = rng.normal(size=(5, 7))
    P = rng.normal(size=arms.n_params)
    x = np.r_[q, u]

    def fast():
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
    f1, d1 = [], []
    for _ in range(5):
        f1.append(median_us(fast, 200, 10))
        d1.append(median_us(drake, 200, 10))
    out["fast_us"] = float(np.median(f1))
    out["drake_us"] = float(np.median(d1))
    out["autodiff_us"] = median_us(ad, 5, 10)
    out["fast_over_drake"] = out["fast_us"] / out["drake_us"]
    out["autodiff_over_fast"] = out["autodiff_us"] / out["fast_us"]
    names = ["iiwa14", "gantry7", "iiwa14", "gantry7"]
    multi = {}
    for k in range(1, 5):
        pk, mis = build(names[:k])
        ak = ArmSet([ArmChain.from_plant(pk, m) for m in mis])
        qk, uk, vk, ack, sk = rng.normal(size=(5, ak.n))
        Pk = rng.normal(size=ak.n_params)

        def fk():
            ak.kinematics(qk, uk).dynamics_products(vk, ack, Pk, sk)

        multi[str(k)] = median_us(fk, 200, 20)
    out["fast_us_by_arms"] = multi
    out["numpy"] = np.__version__
    print(json.dumps(out))


if __name__ == "__main__":
    main()
