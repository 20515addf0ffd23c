"""Wall time of the paper's three runs against a bare Pinocchio loop of the same calls.

Run: ``python benchmarks/paper_run.py`` (add ``--ten-khz`` to also time the default 10 kHz
run). The floor is a plain Python loop making, per step, the calls a simulation cannot
avoid: one ``pin.rnea`` (the controller) and four ``pin.aba`` (RK4), for the same number of
steps. The issue's target: the three runs at dt = 1 ms, without figures, <= 2.5x the floor.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pinocchio as pin

import nftsmc_pin as nf
from nftsmc_pin.exceptions import DiscretizationWarning
from nftsmc_pin.paper import DURATION, Q0
from nftsmc_pin.reproduction import run_paper


def floor_seconds(steps: int) -> float:
    """A bare loop of one RNEA and four ABA calls per step on the paper's arm [s]."""
    model = nf.load_model(nf.paper_urdf())
    data = model.createData()
    q, v, a = Q0.copy(), np.zeros(2), np.zeros(2)
    start = time.perf_counter()
    for _ in range(steps):
        tau = pin.rnea(model, data, q, v, a)
        pin.aba(model, data, q, v, tau)
        pin.aba(model, data, q, v, tau)
        pin.aba(model, data, q, v, tau)
        pin.aba(model, data, q, v, tau)
    return time.perf_counter() - start


def best_of(repeats: int, call) -> float:
    """The shortest of ``repeats`` timings of ``call()`` [s] (the least disturbed one)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    # The paper's TSMC is under-sampled at these rates (docs/reproduction.md); that is known.
    warnings.simplefilter("ignore", DiscretizationWarning)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--ten-khz", action="store_true", help="also time the 10 kHz default")
    args = parser.parse_args()
    run_paper(dt=1e-3, duration=0.01)  # warm up: load the compiled kernels
    dt = 1e-3
    steps = 3 * round(DURATION / dt)
    # Interleaved, so that both see the same machine; the least disturbed of each kept.
    timings = [(best_of(1, lambda: run_paper(dt=dt)), best_of(1, lambda: floor_seconds(steps)))
               for _ in range(args.repeats)]
    ours, floor = (min(column) for column in zip(*timings, strict=True))
    print(f"three paper runs at dt = 1 ms ({steps} steps): {ours:.3f} s; floor {floor:.3f} s; "
          f"ratio {ours / floor:.2f} (target <= 2.5)")
    print(f"per step: ours {ours / steps * 1e6:.2f} us, floor {floor / steps * 1e6:.2f} us")
    if args.ten_khz:
        ten = best_of(1, lambda: run_paper(dt=1e-4))
        print(f"three paper runs at dt = 0.1 ms (default, {30 * steps // 3 // 3 * 3} steps): "
              f"{ten:.2f} s")


if __name__ == "__main__":
    main()
