"""Check the paper's qualitative claims (chattering, TSMC singularity, eq. 24) on our runs."""

import argparse
import math

import numpy as np

from nftsmc_pin.reproduction import run_paper
from nftsmc_pin.sim.metrics import convergence_time, metrics


def settle_time(t, x, tolerance):
    """Per column of ``x``: the first t_k from which |x| < tolerance holds (inf if never)."""
    return convergence_time(t, x, tolerance)


def eq24_bound(result):
    """Eq. 24's t_r at every sample and joint, with c1, c2 frozen at |ė(t)| and V(t) = s(t)²/2.

    c1 = 2 K k2 β |ė|^(β−1), c2 = √2 k2 δ β |ė|^(β−1); inf where ė = 0 (c1 = c2 = 0).
    """
    gains = {name: np.asarray(value) for name, value in result.settings["gains"].items()
             if name in ("k2", "beta", "K", "delta")}
    rate = gains["k2"] * gains["beta"] * np.abs(result.v - result.v_ref) ** (gains["beta"] - 1)
    c1, c2 = 2 * gains["K"] * rate, math.sqrt(2) * gains["delta"] * rate
    root_v = np.abs(result.s) / math.sqrt(2)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = 2 / c1 * np.log((c1 * root_v + c2) / c2)
    return np.where(c1 > 0, bound, np.inf)


def pair(values, spec=".3g"):
    """Two per-joint numbers as one table cell."""
    return " / ".join(format(float(v), spec) for v in values)


def main():
    """Run the three controllers and print the claims table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dt", type=float, default=1e-4, help="control period and RK4 step [s]")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated time [s]")
    parser.add_argument("--t-start", type=float, default=5.0,
                        help="start of the after-transient window [s] (capped at duration/2)")
    parser.add_argument("--tol", type=float, default=1e-3,
                        help="convergence tolerance on |e| [rad] and on |s|")
    args = parser.parse_args()
    t_start = min(args.t_start, args.duration / 2)

    results = run_paper(dt=args.dt, duration=args.duration)
    print(f"dt = {args.dt:g} s, {args.duration:g} s; values are joint 1 / joint 2\n")

    print("(a) chattering: TV = torque variation [N m/s], HF = power share above 10 Hz")
    print(f"{'controller':<10} {'TV, whole run':>20} {'HF, whole run':>20} "
          f"{f'TV, t >= {t_start:g} s':>20} {f'HF, t >= {t_start:g} s':>20}")
    for name, result in results.items():
        whole, late = metrics(result), metrics(result, t_start=t_start)
        print(f"{name:<10} {pair(whole.torque_variation):>20} "
              f"{pair(whole.high_frequency_share, '.2e'):>20} "
              f"{pair(late.torque_variation):>20} {pair(late.high_frequency_share, '.2e'):>20}")

    tsmc = results["TSMC"]
    print(f"\n(b) TSMC singularity guard (|e| < eps = {tsmc.settings['gains']['eps'][0]:g} rad): "
          f"{tsmc.settings['guard_hits']} joint-steps of {tsmc.settings['calls']} calls x "
          f"{tsmc.v.shape[1]} joints, guard_share = {metrics(tsmc).guard_share:.3e}")

    print(f"\n(c) convergence, tolerance {args.tol:g}: the first t [s] from which |e| stays "
          "below it (metrics),\nat which |s| first falls below it, from which |s| stays below it")
    print(f"{'controller':<10} {'|e| stays':>16} {'|s| first':>16} {'|s| stays':>16}")
    for name, result in results.items():
        below = np.abs(result.s) < args.tol
        first = np.where(below.any(axis=0), result.t[below.argmax(axis=0)], np.inf)
        print(f"{name:<10} {pair(metrics(result, tolerance=args.tol).convergence_time):>16} "
              f"{pair(first):>16} {pair(settle_time(result.t, result.s, args.tol)):>16}")

    nftsmc = results["NFTSMC"]
    bound = eq24_bound(nftsmc)
    rises = np.mean(np.diff(nftsmc.s**2, axis=0) > 0, axis=0)
    print("\nNFTSMC, eq. 24 along the run: t_r(t) [s] with c1, c2 at |ė(t)| and V(t) = s(t)²/2;"
          "\ninf = samples with ė = 0, > run = samples with t_r > duration, V rises = share of"
          " steps where V grew")
    print(f"{'joint':<6} {'t_r(0)':>9} {'min':>9} {'median':>9} {'max finite':>11} {'inf':>5} "
          f"{'> run':>7} {'min t + t_r':>12} {'V rises':>8}")
    for j, column in enumerate(bound.T):
        finite = np.isfinite(column)
        values = column[finite]
        print(f"{j + 1:<6} {column[0]:9.3g} {values.min():9.3g} {np.median(values):9.3g} "
              f"{values.max():11.3g} {np.count_nonzero(~finite):5d} "
              f"{np.count_nonzero(column > args.duration):7d} "
              f"{(nftsmc.t[finite] + values).min():12.3g} {rises[j]:8.3f}")


if __name__ == "__main__":
    main()
