"""The paper's Section IV through the Python API: three controllers, Table II, Figs. 1-3."""

import argparse

from nftsmc_pin.reproduction import format_table, run_paper, summarise
from nftsmc_pin.viz.plots import paper_figures

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--dt", type=float, default=1e-4, help="control period and RK4 step [s]")
parser.add_argument("--duration", type=float, default=20.0, help="simulated time [s]")
parser.add_argument("--out", default="results/paper_2dof", help="folder for the figures")
args = parser.parse_args()

# NFTSMC, TSMC and SMC with the gains of Section IV-B, q0 = [pi/3, pi/3], eq. 25.
results = run_paper(dt=args.dt, duration=args.duration)
print(format_table(summarise(results)))  # ours beside Table II
for path in paper_figures(results, args.out):
    print("wrote", path)
