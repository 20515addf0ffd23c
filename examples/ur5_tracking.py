"""A UR5 from example-robot-data follows a smooth point-to-point move under NFTSMC."""

import argparse

import numpy as np
import pinocchio as pin

import nftsmc_pin as nf
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.metrics import metrics
from nftsmc_pin.sim.reference import QuinticReference
from nftsmc_pin.viz.plots import paper_figures

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
parser.add_argument("--out", default="results/ur5_tracking", help="folder for the figures")
args = parser.parse_args()

model = nf.load_model(nf.example_robot_urdf("ur5"))
controller = nf.NFTSMC(model, k1=5.0, k2=0.8, gamma=1.5, beta=1.2, rho=2.0, delta=0.1, K=5.0,
                       torque_limit="urdf")  # the UR5's effort limits, 150 and 28 N m
goal = np.array([0.8, -0.6, 1.0, -0.5, 0.7, 0.3])  # [rad] from the zero configuration
reference = QuinticReference(start=0.0, goal=goal, duration=2.0, t_start=0.5)
q0 = pin.neutral(model) + 0.05  # start 0.05 rad off the reference on every joint
result = simulate(model, controller, reference, q0, np.zeros(model.nv), args.duration, 1e-3)
m = metrics(result, tolerance=1e-3)
print("IAE per joint [rad s]:", np.round(m.iae, 5))
print("peak torque [N m]:   ", np.round(m.peak_torque, 1))
print("final |e| [rad]:     ", np.abs(result.e[-1]).max())
for path in paper_figures({"NFTSMC": result}, args.out):
    print("wrote", path)
