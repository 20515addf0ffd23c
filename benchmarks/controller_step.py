"""Time one controller step (``compute``) against one bare ``pin.rnea`` call.

Run: ``python benchmarks/controller_step.py`` (needs the test extra for the UR5).
Prints, per robot and controller, the median time of ``compute`` and of ``pin.rnea`` on
the same model, measured in this process, and their ratio. Computed torque is timed twice:
plain (``hold_period=None``) and at the period's mid-point (``hold_period=1e-3``, what a
run uses by default: "(hold)"). The target is compute <= 5x rnea.
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
from _timing import median_time  # benchmarks/_timing.py, beside this script

import nftsmc_pin as nf
from nftsmc_pin.paper import NFTSMC_GAINS, SMC_GAINS, TSMC_GAINS


def time_robot(robot: str, model: pin.Model, repeats: int, number: int) -> None:
    """Print one row per controller for ``model``."""
    data = model.createData()
    rng = np.random.default_rng(0)
    q, q_ref = pin.randomConfiguration(model), pin.randomConfiguration(model)
    v, v_ref, a_ref = (rng.standard_normal(model.nv) for _ in range(3))
    controllers = [
        nf.NFTSMC(model, **NFTSMC_GAINS),
        nf.SMC(model, **SMC_GAINS),
        nf.TSMC(model, **TSMC_GAINS),
        nf.ComputedTorque(model, hold_period=None),  # the plain law
        nf.ComputedTorque(model, hold_period=1e-3),  # at the period's mid-point, as in runs
    ]
    for controller in controllers:
        label = controller.name + (" (hold)" if getattr(controller, "hold_period", None) else "")
        compute = controller.compute
        for _ in range(number):  # warm up: the compiled kernel, caches, the CPU's clock
            compute(q, v, q_ref, v_ref, a_ref)
        # rnea timed right before and after, the smaller median kept: the least disturbed
        rnea = min(median_time(lambda: pin.rnea(model, data, q, v, a_ref), repeats, number)
                   for _ in range(2))
        step = median_time(lambda c=compute: c(q, v, q_ref, v_ref, a_ref), repeats, number)
        print(f"{robot:<10} {label:<22} {step * 1e6:12.2f} {rnea * 1e6:10.2f} "
              f"{step / rnea:6.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--number", type=int, default=20000)
    args = parser.parse_args()
    print(f"{'robot':<10} {'controller':<22} {'compute [us]':>12} {'rnea [us]':>10} {'ratio':>6}")
    for robot, path in {"two_link": nf.paper_urdf(), "ur5": nf.example_robot_urdf("ur5")}.items():
        time_robot(robot, nf.load_model(path), args.repeats, args.number)


if __name__ == "__main__":
    main()
