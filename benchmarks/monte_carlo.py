"""Throughput of Monte Carlo engines: the engine rows of issue 12's target table.

Run: ``python benchmarks/monte_carlo.py`` (about 6 minutes on a quiet 2-core machine;
``--quick`` for a short look: 2 s runs, fewer of them). Two studies on the paper's arm at
1 kHz:

* the shipped study file (``examples/data/paper_montecarlo.toml``, 20 s runs): every run
  samples its own plant (payload, mass scale), so no two runs share one;
* a fixed-plant study (the paper scenario, NFTSMC, sampled initial error and sine
  disturbance): the runs share their plant, so the batched simulator can advance them
  together.

Throughput is in runs per second against the serial floor: a bare Python loop of the
Pinocchio calls one run cannot avoid (per step one ``pin.rnea`` and four ``pin.aba``),
measured again just before each row, so that each ratio compares two measurements under
about the same load. The machine's load average is printed with each row: the figures are
only as quiet as it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

import nftsmc_pin as nf
from nftsmc_pin.exceptions import DiscretizationWarning, EngineNotice
from nftsmc_pin.paper import Q0
from nftsmc_pin.study import Study, monte_carlo
from nftsmc_pin.study.scenario import Scenario

SHIPPED = Path(__file__).resolve().parents[1] / "examples" / "data" / "paper_montecarlo.toml"
PAPER_REFERENCE = {"kind": "sinusoid", "offset": [np.pi / 4, -np.pi / 3],
                   "amplitude": [np.pi / 6, np.pi / 3], "frequency": 0.1,
                   "phase": [0.0, np.pi / 2]}


def paper_study(duration: float) -> Study:
    """The paper's run with a sampled initial error and sine disturbance (a fixed plant)."""
    scenario = Scenario(urdf=str(nf.paper_urdf()), controller="nftsmc", duration=duration,
                        dt=1e-3, reference=PAPER_REFERENCE,
                        initial_error=[np.pi / 3 - np.pi / 4, np.pi / 3],
                        disturbance={"sine_frequency": 0.5})
    return Study(scenario, {"initial_error": (0.0, 0.3), "disturbance.sine": (0.0, 2.0)})


def shipped_study(duration: float | None) -> Study:
    """The shipped study file (its duration replaced for the quick form)."""
    study = Study.from_toml(SHIPPED)
    if duration is not None:
        study = Study(dataclasses.replace(study.scenario, duration=duration), study.ranges)
    return study


def floor_runs_per_second(duration: float, runs: int = 3) -> float:
    """Runs per second of the bare loop (one rnea and four aba per step), best of three."""
    model = nf.load_model(nf.paper_urdf())
    data = model.createData()
    q, v, a = Q0.copy(), np.zeros(2), np.zeros(2)
    steps = round(duration / 1e-3)
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(runs * steps):
            tau = pin.rnea(model, data, q, v, a)
            for _ in range(4):
                pin.aba(model, data, q, v, tau)
        best = min(best, time.perf_counter() - start)
    return runs / best


def measure(study: Study, controllers, n: int, engine: str, **options) -> dict:
    """Wall time, runs per second, the floor just before, and the engine auto chose."""
    floor = floor_runs_per_second(study.scenario.duration)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", EngineNotice)
        start = time.perf_counter()
        table = monte_carlo(study, controllers, n=n, seed=0, engine=engine, **options)
        wall = time.perf_counter() - start
    notices = [str(w.message) for w in caught if w.category is EngineNotice]
    runs = len(table.rows)
    return {"runs": runs, "wall": wall, "rate": runs / wall, "floor": floor,
            "ok": sum(r["status"] == "ok" for r in table.rows),
            "notice": notices[0].split(": ", 1)[1] if notices else ""}


def main() -> None:
    warnings.simplefilter("ignore", DiscretizationWarning)  # the paper's TSMC, known
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 s runs, fewer of them")
    args = parser.parse_args()
    duration = 2.0 if args.quick else 20.0
    samples, fixed_runs = (10, 100) if args.quick else (100, 1000)
    shipped = shipped_study(duration if args.quick else None)
    fixed = paper_study(duration)
    controllers = ["nftsmc", "tsmc", "smc"]
    load_before = os.getloadavg()
    monte_carlo(paper_study(0.01), ["nftsmc"], n=2, engine="batched")  # compile, warm up

    rows, notes = [], []

    def row(what, result, measure_text, target):
        result["load"] = os.getloadavg()[0]
        rows.append((what, result, measure_text, target))
        if result["notice"]:
            notes.append(f"{what}: {result['notice']}")
        print(f"  measured: {what}: {result['runs']} runs in {result['wall']:.1f} s",
              flush=True)

    shipped_what = f"shipped file, {samples} samples x 3 controllers"
    auto = measure(shipped, controllers, samples, "auto")
    row(f"{shipped_what}, default engine (auto)", auto,
        f"{auto['rate'] / auto['floor']:.2f} x floor", ">= 1.0")
    serial = measure(shipped, controllers, samples, "serial")
    row(f"{shipped_what}, --engine serial", serial,
        f"{serial['rate'] / serial['floor']:.2f} x floor", "")
    batched = measure(shipped, controllers, samples, "batched")
    row(f"{shipped_what}, --engine batched", batched,
        f"{batched['rate'] / serial['rate']:.2f} x serial "
        f"({batched['rate'] / batched['floor']:.2f} x floor)", ">= 1.0")
    fixed_what = f"fixed-plant study, {fixed_runs} runs"
    fixed_auto = measure(fixed, ["nftsmc"], fixed_runs, "auto")
    row(f"{fixed_what}, default engine (auto)", fixed_auto,
        f"{fixed_auto['wall']:.1f} s ({fixed_auto['rate'] / fixed_auto['floor']:.2f} x floor)",
        "<= 35 s" if not args.quick else "")
    fixed_batched = measure(fixed, ["nftsmc"], fixed_runs, "batched")
    row(f"{fixed_what}, --engine batched", fixed_batched,
        f"{fixed_batched['rate'] / fixed_batched['floor']:.2f} x floor", "")
    dask = measure(fixed, ["nftsmc"], fixed_runs, "dask", workers=2)
    row(f"{fixed_what}, Dask LocalCluster, 2 workers", dask,
        f"{dask['rate'] / fixed_batched['rate']:.2f} x batched "
        f"({dask['rate'] / dask['floor']:.2f} x floor)", ">= 0.7")
    load_after = os.getloadavg()

    print()
    print(f"Paper's arm at 1 kHz, {duration:g} s runs; floor: bare rnea + 4 aba per step, "
          f"measured before each row. Load average (1, 5, 15 min): before "
          f"{', '.join(f'{x:.1f}' for x in load_before)}; after "
          f"{', '.join(f'{x:.1f}' for x in load_after)}; {os.cpu_count()} cores.")
    print()
    print("| what | runs | wall [s] | runs/s | floor runs/s | measure | target | load |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for what, result, measure_text, target in rows:
        print(f"| {what} | {result['runs']} | {result['wall']:.1f} | {result['rate']:.2f} | "
              f"{result['floor']:.2f} | {measure_text} | {target} | {result['load']:.1f} |")
    print()
    for note in notes:
        print(f"- {note}")
    print("- Dask's wall time includes starting its LocalCluster; batched: this process, one "
          "OpenMP thread.")


if __name__ == "__main__":
    main()
