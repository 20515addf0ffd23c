"""Time a MuJoCo plant's step against our RK4 plant's, per control period and per study.

Run: ``python benchmarks/mujoco_step.py`` (needs the mujoco and test extras; about two
minutes; ``--quick`` for a short look). Prints, on the paper's arm and a UR5:

* the bare floors: one MuJoCo RK4 ``mj_step`` and our RK4 step's four ``pin.aba`` calls;
* one control period of :func:`nftsmc_pin.sim.loop.simulate` (NFTSMC, dt = 1 ms, one
  integrator step per period) on each plant, without and with an external torque (which
  MuJoCo's loop applies through a Python passive-force callback, four calls a step);
* a Monte Carlo study of the paper scenario (serial, and 2 processes) on each plant.

``--agreement`` prints instead the numbers of docs/mujoco.md: the largest gap in tracking
error between the two plants over 5 s at 1 kHz (two RK4 steps per period, a sine
disturbance) on three robots under NFTSMC and computed torque, and the gap a point-mass
inertia floor costs on the paper's arm.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from _timing import median_time  # benchmarks/_timing.py, beside this script

import nftsmc_pin as nf
from nftsmc_pin.mujoco.plant import MujocoPlant
from nftsmc_pin.paper import NFTSMC_GAINS
from nftsmc_pin.sim.disturbance import Friction, SinusoidTorque
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.reference import SinusoidReference
from nftsmc_pin.study import monte_carlo
from nftsmc_pin.study.montecarlo import Study
from nftsmc_pin.study.scenario import Scenario


def floors(name: str, plant: MujocoPlant, repeats: int) -> None:
    """One mj_step (RK4) and four pin.aba, at a random state."""
    model, data = plant.model, plant.model.createData()
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    v, tau = np.full(model.nv, 0.1), np.zeros(model.nv)
    m = plant.mj_model
    m.opt.timestep = 1e-3
    d = mujoco.MjData(m)
    plant.to_mujoco(d, q, v)

    def four_aba():
        for _ in range(4):
            pin.aba(model, data, q, v, tau)

    step = median_time(lambda: mujoco.mj_step(m, d), repeats, 2000)
    aba = median_time(four_aba, repeats, 2000)
    print(f"{name:<10} {'floor':<22} {'mj_step (RK4)':>14} {step * 1e6:8.2f} µs   "
          f"{'4 pin.aba':>12} {aba * 1e6:8.2f} µs")


def periods(name: str, plant: MujocoPlant, duration: float, repeats: int) -> None:
    """One control period of simulate() on each plant, without and with a disturbance."""
    model = plant.model
    law = nf.NFTSMC(model, **NFTSMC_GAINS)
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    q_ref0, v0, _ = reference.at(model, 0.0)
    q0 = pin.integrate(model, q_ref0, np.full(model.nv, 0.1))
    steps = round(duration / 1e-3)
    for label, disturbance in (("no disturbance", None),
                               ("sine disturbance", SinusoidTorque(1.0, 1.0))):
        times = {}
        for engine, target in (("ours", model), ("mujoco", plant)):
            simulate(target, law, reference, q0, v0, 0.1, 1e-3, disturbance=disturbance)
            samples = []
            for _ in range(repeats):
                start = time.perf_counter()
                simulate(target, law, reference, q0, v0, duration, 1e-3,
                         disturbance=disturbance)
                samples.append((time.perf_counter() - start) / steps)
            times[engine] = min(samples)  # the least disturbed (the machine is shared)
        print(f"{name:<10} {label:<22} {'ours':>14} {times['ours'] * 1e6:8.2f} µs   "
              f"{'mujoco':>12} {times['mujoco'] * 1e6:8.2f} µs   "
              f"ratio {times['mujoco'] / times['ours']:5.2f}")


def study(runs: int, duration: float) -> None:
    """The paper scenario with sampled mass and disturbance, on each plant and engine."""
    ranges = {"plant.mass_scale": (0.8, 1.2), "disturbance.sine": (0.0, 2.0)}
    for engine in ("serial", "processes"):
        walls = {}
        for plant_engine in ("pinocchio", "mujoco"):
            scenario = Scenario(urdf=str(nf.paper_urdf()), duration=duration,
                                plant_engine=plant_engine)
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                table = monte_carlo(Study(scenario, ranges), controllers=["nftsmc"], n=runs,
                                    engine=engine, workers=2, out=Path(out))
                walls[plant_engine] = time.perf_counter() - start
            assert all(row["status"] == "ok" for row in table.rows), table.rows
        print(f"study {engine:<10} {runs} runs x {duration:g} s: ours "
              f"{walls['pinocchio']:6.2f} s ({runs / walls['pinocchio']:5.2f} runs/s), "
              f"mujoco {walls['mujoco']:6.2f} s ({runs / walls['mujoco']:5.2f} runs/s), "
              f"ratio {walls['mujoco'] / walls['pinocchio']:5.2f}")


def agreement() -> None:
    """The largest |e_mujoco - e_ours| over 5 s at 1 kHz, and the cost of a point-mass floor."""
    robots = {"paper arm": nf.paper_urdf(), "UR5": nf.example_robot_urdf("ur5"),
              "double pendulum": nf.example_robot_urdf("double_pendulum")}
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    for name, path in robots.items():
        plant = MujocoPlant(path)
        model = plant.model.copy()
        friction = Friction(viscous=np.array(model.damping))
        model.damping[:] = 0.0  # applied once, as explicit friction
        q_ref0, v0, _ = reference.at(model, 0.0)
        q0 = pin.integrate(model, q_ref0, np.full(model.nv, 0.1))
        for law in (nf.NFTSMC(model, **NFTSMC_GAINS), nf.ComputedTorque(model, kp=100.0,
                                                                         kd=20.0)):
            for disturbance in (None, SinusoidTorque(2.0, 1.0)):
                options = {"substeps": 2, "disturbance": disturbance}
                ours = simulate(model, law, reference, q0, v0, 5.0, 1e-3, friction=friction,
                                **options)
                theirs = simulate(plant, law, reference, q0, v0, 5.0, 1e-3, **options)
                print(f"{name:<16} {law.name:<15} "
                      f"{'sine 2 N m' if disturbance else 'none':<11} "
                      f"max |de| = {np.abs(ours.e - theirs.e).max():.2g} rad")
    model = nf.load_model(nf.paper_urdf())
    law = nf.NFTSMC(model, **NFTSMC_GAINS)
    q_ref0, v0, _ = reference.at(model, 0.0)
    q0 = pin.integrate(model, q_ref0, np.full(model.nv, 0.1))
    ours = simulate(model, law, reference, q0, v0, 5.0, 1e-3, substeps=2)
    for floor in (None, 1e-9, 1e-6, 1e-4):
        plant = MujocoPlant(nf.paper_urdf(), point_mass_inertia=floor)
        run = simulate(plant, law, reference, q0, v0, 5.0, 1e-3, substeps=2)
        print(f"paper arm, point_mass_inertia = {floor}: max |de| = "
              f"{np.abs(run.e - ours.e).max():.3g} rad")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer and shorter runs")
    parser.add_argument("--agreement", action="store_true",
                        help="print the agreement numbers of docs/mujoco.md instead")
    args = parser.parse_args()
    if args.agreement:
        agreement()
        return
    repeats, duration, runs = (3, 1.0, 4) if args.quick else (7, 5.0, 20)
    print(f"mujoco {mujoco.__version__}, pinocchio {pin.__version__}")
    for name, path in (("paper arm", nf.paper_urdf()), ("UR5", nf.example_robot_urdf("ur5"))):
        plant = MujocoPlant(path)
        floors(name, plant, repeats)
        periods(name, plant, duration, repeats)
    study(runs, duration)


if __name__ == "__main__":
    main()
