"""A study run as a separate process, for the tests that kill it or race it.

``python tests/study/_study_child.py OUT ENGINE N DURATION MODE [--resume]``: the paper's arm, SMC
and NFTSMC, with MODE "shared" (sampled initial error and disturbance: the runs share their
plant), "plants" (a sampled payload: every run on its own plant) or "gains" (a sampled
gain: no two runs can be batched).
"""

from __future__ import annotations

import sys
import warnings

import nftsmc_pin as nf
from nftsmc_pin.study import Study, monte_carlo
from nftsmc_pin.study.scenario import Scenario

MODES = {
    "shared": {"initial_error": (-0.1, 0.1), "disturbance.sine": (0.0, 2.0)},
    "plants": {"plant.payload": (0.0, 1.0)},
    "gains": {"gains.K": (5.0, 15.0)},
}


def child_study(duration: float, mode: str) -> Study:
    """The study the child runs (also built by the tests, for the reference table)."""
    return Study(Scenario(urdf=str(nf.paper_urdf()), duration=duration), MODES[mode])


def main() -> None:
    warnings.simplefilter("ignore")
    out, engine, n, duration = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    monte_carlo(child_study(duration, sys.argv[5]), ("smc", "nftsmc"), n=n, seed=0,
                engine=engine, workers=2, out=out, resume="--resume" in sys.argv)
    print("done", flush=True)


if __name__ == "__main__":
    main()
