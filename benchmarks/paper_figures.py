"""Wall time of ``paper_figures`` (the four PNG figures of ``nftsmc-pin paper``).

Run: ``python benchmarks/paper_figures.py`` simulates the paper's three runs at its default
10 kHz (200 000 samples per curve) and times the figures drawn from them; with
``--results DIR`` it reads the runs that ``nftsmc-pin paper --out DIR`` saved instead.
To compare with another version of the library, run this script with ``PYTHONPATH``
pointing at that version's checkout: the script only calls ``paper_figures``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from nftsmc_pin.exceptions import DiscretizationWarning
from nftsmc_pin.reproduction import run_paper
from nftsmc_pin.sim.result import Result
from nftsmc_pin.viz.plots import paper_figures


def load_or_run(results: str | None, dt: float) -> dict[str, Result]:
    """The paper's runs: read from ``results`` (``<name>.npz``) or simulated at ``dt``."""
    if results:
        return {name: Result.load(Path(results) / f"{name.lower()}.npz")
                for name in ("NFTSMC", "TSMC", "SMC")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        return run_paper(dt=dt)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", help="folder written by nftsmc-pin paper --out")
    parser.add_argument("--dt", type=float, default=1e-4, help="control period when simulating")
    parser.add_argument("--repeats", type=int, default=3, help="timings; the best is kept")
    args = parser.parse_args()
    results = load_or_run(args.results, args.dt)
    samples = next(iter(results.values())).t.size
    times = []
    with tempfile.TemporaryDirectory() as out:
        paper_figures(results, out)  # warm-up: matplotlib's imports and font cache
        for _ in range(args.repeats):
            start = time.perf_counter()
            paper_figures(results, out)
            times.append(time.perf_counter() - start)
    print(f"paper_figures on {len(results)} runs of {samples} samples: best {min(times):.2f} s, "
          f"median {np.median(times):.2f} s of {args.repeats}")


if __name__ == "__main__":
    main()
