"""Throughput of Monte Carlo engines on the paper scenario (20 s at 1 kHz, NFTSMC).

Run: ``python benchmarks/monte_carlo.py`` (about 5 minutes on 2 cores; ``--quick`` for a
short look). The runs share the paper's plant and vary their initial error and a sine
disturbance, so the batched engine can advance them together. Throughput is in runs per
second, against the serial floor: a bare Python loop of the Pinocchio calls one run cannot
avoid (per step one ``pin.rnea`` and four ``pin.aba``). The issue's target for the batched
engine: 1000 runs in <= 60 s, >= 3x the floor's throughput.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pinocchio as pin

import nftsmc_pin as nf
from nftsmc_pin.exceptions import DiscretizationWarning
from nftsmc_pin.paper import Q0
from nftsmc_pin.scenario import Scenario
from nftsmc_pin.study import Study, monte_carlo

PAPER_REFERENCE = {"kind": "sinusoid", "offset": [np.pi / 4, -np.pi / 3],
                   "amplitude": [np.pi / 6, np.pi / 3], "frequency": 0.1,
                   "phase": [0.0, np.pi / 2]}


def paper_study(duration: float) -> Study:
    """The paper's run, with a sampled initial error and sine disturbance."""
    scenario = Scenario(urdf=str(nf.paper_urdf()), controller="nftsmc", duration=duration,
                        dt=1e-3, reference=PAPER_REFERENCE,
                        initial_error=[np.pi / 3 - np.pi / 4, np.pi / 3],
                        disturbance={"sine_frequency": 0.5})
    return Study(scenario, {"initial_error": (0.0, 0.3), "disturbance.sine": (0.0, 2.0)})


def floor_runs_per_second(duration: float, runs: int = 3) -> float:
    """Runs per second of the bare loop (one rnea and four aba per step)."""
    model = nf.load_model(nf.paper_urdf())
    data = model.createData()
    q, v, a = Q0.copy(), np.zeros(2), np.zeros(2)
    steps = round(duration / 1e-3)
    start = time.perf_counter()
    for _ in range(runs * steps):
        tau = pin.rnea(model, data, q, v, a)
        for _ in range(4):
            pin.aba(model, data, q, v, tau)
    return runs / (time.perf_counter() - start)


def throughput(study: Study, runs: int, engine: str, **options) -> tuple[float, float]:
    """(runs per second, wall time [s]) of ``runs`` NFTSMC runs on ``engine``."""
    start = time.perf_counter()
    table = monte_carlo(study, controllers=["nftsmc"], n=runs, seed=0, engine=engine, **options)
    wall = time.perf_counter() - start
    failed = [r for r in table.rows if r["status"] != "ok"]
    assert not failed, failed[:1]
    return runs / wall, wall


def main() -> None:
    # The paper's TSMC is under-sampled at these rates (docs/reproduction.md); that is known.
    warnings.simplefilter("ignore", DiscretizationWarning)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer runs, 2 s runs")
    args = parser.parse_args()
    duration = 2.0 if args.quick else 20.0
    study = paper_study(duration)
    small, large = (4, 64) if args.quick else (20, 1000)
    monte_carlo(paper_study(0.01), controllers=["nftsmc"], n=2, engine="batched")  # compile
    floor = floor_runs_per_second(duration)
    print(f"paper scenario, {duration:g} s at 1 kHz, NFTSMC; serial floor {floor:.2f} runs/s")
    print(f"{'engine':<24} {'runs':>6} {'wall [s]':>9} {'runs/s':>8} {'x floor':>8}")

    def row(label, runs, engine, **options):
        rate, wall = throughput(study, runs, engine, **options)
        print(f"{label:<24} {runs:>6} {wall:9.1f} {rate:8.2f} {rate / floor:8.2f}", flush=True)

    row("serial", small, "serial")
    row("processes, 2 workers", small, "processes", workers=2)
    for workers in (1, 2):
        row(f"dask, {workers} worker(s)", small, "dask", workers=workers)
    for batch in (16, 64, 256) if not args.quick else (16, 64):
        row(f"batched, batch {batch}", max(batch, small * 4), "batched", batch_size=batch)
    row("batched, batch 256", large, "batched", batch_size=256)


if __name__ == "__main__":
    main()
