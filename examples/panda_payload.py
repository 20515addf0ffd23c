"""A Panda carries a payload its controllers do not know: NFTSMC against SMC and TSMC."""

import argparse

import numpy as np

import nftsmc_pin as nf
from nftsmc_pin.model.perturb import add_payload
from nftsmc_pin.paper import NFTSMC_GAINS, SMC_GAINS, TSMC_GAINS
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.metrics import metrics
from nftsmc_pin.sim.reference import default_reference
from nftsmc_pin.viz.plots import paper_figures

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--payload", type=float, default=2.0, help="unknown payload [kg]")
parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
parser.add_argument("--out", default="results/panda_payload", help="folder for the figures")
args = parser.parse_args()

fingers = ("panda_finger_joint1", "panda_finger_joint2")
nominal = nf.load_model(nf.example_robot_urdf("panda"), lock_joints=fingers)
plant = add_payload(nominal, args.payload, frame="panda_hand_tcp")  # what the robot really is
# 0.3 rad at 0.25 Hz inside each joint's range (q4 = 0 and q6 = 0 are at or outside the
# Panda's: those joints swing about the middle of their ranges)
reference = default_reference(nominal, amplitude=0.3, frequency=0.25, initial_error=0.0)
q0, _, _ = reference.at(plant, 0.0)
controllers = {"NFTSMC": nf.NFTSMC(nominal, **NFTSMC_GAINS), "SMC": nf.SMC(nominal, **SMC_GAINS),
               "TSMC": nf.TSMC(nominal, **TSMC_GAINS)}
results = {}
print(f"{'':<8} {'IAE Σ [rad s]':>14} {'effort Σ':>12} {'peak τ [N m]':>13}")
for name, controller in controllers.items():
    results[name] = simulate(plant, controller, reference, q0, np.zeros(nominal.nv),
                             args.duration, 5e-4, actuator_limit="urdf")  # 87 / 12 N m
    m = metrics(results[name])
    print(f"{name:<8} {m.iae.sum():14.4f} {m.effort.sum():12.4g} {m.peak_torque.max():13.1f}")
for path in paper_figures(results, args.out):
    print("wrote", path)
