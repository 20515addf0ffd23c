"""A study run as a separate process, for the tests that kill it or race it.

``python tests/_study_child.py OUT ENGINE N DURATION [--resume] [--shared]``: the paper's
arm, SMC and NFTSMC, a sampled payload (every run on its own plant) unless ``--shared``
(sampled initial error and disturbance: the runs share their plant).
"""

from __future__ import annotations

import sys
import warnings

import nftsmc_pin as nf
from nftsmc_pin.scenario import Scenario
from nftsmc_pin.study import Study, monte_carlo


def child_study(duration: float, shared: bool) -> Study:
    """The study the child runs (also built by the tests, for the reference table)."""
    ranges = ({"initial_error": (-0.1, 0.1), "disturbance.sine": (0.0, 2.0)} if shared
              else {"plant.payload": (0.0, 1.0)})
    return Study(Scenario(urdf=str(nf.paper_urdf()), duration=duration), ranges)


def main() -> None:
    warnings.simplefilter("ignore")
    out, engine, n, duration = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    monte_carlo(child_study(duration, "--shared" in sys.argv), ("smc", "nftsmc"), n=n, seed=0,
                engine=engine, workers=2, out=out, resume="--resume" in sys.argv)
    print("done", flush=True)


if __name__ == "__main__":
    main()
