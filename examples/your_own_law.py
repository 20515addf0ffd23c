"""Your own control law beside NFTSMC and SMC, in one Monte Carlo study on the paper's arm."""

import argparse
import dataclasses
from pathlib import Path

from laws.pd_gravity import PDGravity  # a module of its own: worker processes import it

import nftsmc_pin as nf

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--runs", type=int, default=100, help="samples (each run by 3 controllers)")
parser.add_argument("--duration", type=float, default=None, help="override the 20 s runs [s]")
parser.add_argument("--engine", default="auto", help="auto, serial, processes, dask, batched")
parser.add_argument("--out", default="results/your_own_law", help="output folder")
args = parser.parse_args()

study = nf.Study.from_toml(Path(__file__).parent / "data" / "paper_montecarlo.toml")
if args.duration:
    study.scenario = dataclasses.replace(study.scenario, duration=args.duration)
# The class itself, beside the library's laws by name: its rows are labelled "PD+G".
table = nf.monte_carlo(study, [PDGravity, "nftsmc", "smc"], n=args.runs, seed=2026,
                       engine=args.engine)
Path(args.out).mkdir(parents=True, exist_ok=True)
table.to_csv(Path(args.out) / "table.csv")
print(f"{args.runs} samples of examples/data/paper_montecarlo.toml; IAE summed over the joints "
      "[rad s]")
for name, entry in table.summary().items():
    iae = entry.get("iae", {})
    print(f"{name:<7} ok {entry['ok']:>4}/{entry['runs']}  IAE median {iae.get('median', 0):8.3f}"
          f"  p90 {iae.get('p90', 0):8.3f}  max {iae.get('max', 0):8.3f}")
