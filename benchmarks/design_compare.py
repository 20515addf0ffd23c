"""The design page's comparison table and the design's speed figures (docs/design.md).

For each robot of :mod:`nftsmc_pin.robust.cases`: the designed SMC, TSMC and NFTSMC (exact
sign), an NFTSMC designed with the paper's smooth sign (j = 2), and the paper's Section IV-B
gains of the three laws on the same budget, each checked by ``verify(n)``. Prints Markdown
tables (one row per controller) and the wall time of every design and verification.

    python benchmarks/design_compare.py --runs 50            # the table (about 5 minutes)
    python benchmarks/design_compare.py --speed              # design UR5, verify(200)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from nftsmc_pin import paper
from nftsmc_pin.robust import design
from nftsmc_pin.robust.cases import CASES, case

PAPER_GAINS = {"nftsmc": paper.NFTSMC_GAINS, "smc": paper.SMC_GAINS, "tsmc": paper.TSMC_GAINS}


def rows_for(name: str, runs: int, seed: int, dt: float):
    model, budget, reference = case(name)
    rows = []
    designs = {}
    for label, law, j in (("SMC (designed)", "smc", None), ("TSMC (designed)", "tsmc", None),
                          ("NFTSMC (designed, exact sign)", "nftsmc", None),
                          ("NFTSMC (designed, sign_2)", "nftsmc", 2)):
        started = time.perf_counter()
        d = design(model, law, budget, dt=dt, reference=reference, j=j)
        design_s = time.perf_counter() - started
        designs.setdefault(law, d)
        rows.append((label, d, design_s))
    for law in ("smc", "tsmc", "nftsmc"):
        base = designs[law]
        rows.append((f"{law.upper()} (paper's gains)", dataclasses.replace(
            base, gains=dict(PAPER_GAINS[law])), 0.0))
    table = []
    for label, d, design_s in rows:
        started = time.perf_counter()
        report = d.verify(runs, seed)
        verify_s = time.perf_counter() - started
        g = d.guarantee
        paper_gains = "paper" in label
        if paper_gains:
            switching = (d.gains["rho"] + d.gains["delta"] if d.law == "nftsmc"
                         else d.gains["K"])
            met = "no: gain " + f"{float(np.min(switching)):.3g} < Δ_eff " \
                                f"{float(np.max(g.delta_u_sd)):.3g}"
        else:
            met = "yes" if g.held else "lost: " + ", ".join(x.split(":")[0] for x in g.lost)
        table.append({
            "robot": name, "controller": label, "design_s": design_s, "verify_s": verify_s,
            "iae": report.median("iae"), "effort": report.median("effort"),
            "torque_variation": report.median("torque_variation"),
            "hf_share": report.median("high_frequency_share"),
            "worst_e": float(np.nanmax(report.worst_e_any)),
            "worst_e_after": float(np.nanmax(report.worst_e)),
            "e_bound": float(np.max(g.e_ultimate)), "peak_tau_ratio": float(np.nanmax(
                report.peak_torque / g.effort_limit)),
            "diverged": report.diverged, "guarantee": met,
            "verify": "passed" if report.passed else "failed",
            "failures": report.failures,
            "conservatism_min": float(np.nanmin(report.conservatism)) if not paper_gains
            else None,
            "conservatism_max": float(np.nanmax(report.conservatism)) if not paper_gains
            else None,
            "ascent_gain": float(np.max(d.bound.ascent_gain)),
        })
        print(json.dumps(table[-1]), flush=True)
    return table


def markdown(table):
    lines = ["| robot | controller | IAE [rad s] | effort [N² m² s] | torque variation [N m/s] |"
             " worst \\|e\\| (after settling) [rad] | \\|e\\| bound [rad] | peak τ / limit |"
             " guarantee | verify |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in table:
        diverged = f" ({r['diverged']} diverged)" if r["diverged"] else ""
        lines.append(f"| {r['robot']} | {r['controller']} | {r['iae']:.4g} | {r['effort']:.4g} |"
                     f" {r['torque_variation']:.4g} | {r['worst_e']:.3g} ({r['worst_e_after']:.3g})"
                     f" | {r['e_bound']:.3g} | {r['peak_tau_ratio']:.2f} | {r['guarantee']} |"
                     f" {r['verify']}{diverged} |")
    return "\n".join(lines)


def speed(dt: float):
    model, budget, reference = case("ur5")
    for law in ("smc", "tsmc", "nftsmc"):
        started = time.perf_counter()
        d = design(model, law, budget, dt=dt, reference=reference)
        print(f"design ur5 {law}: {time.perf_counter() - started:.2f} s", flush=True)
    for law in ("smc", "nftsmc"):
        d = design(model, law, budget, dt=dt, reference=reference)
        started = time.perf_counter()
        report = d.verify(200, 0)
        print(f"verify(200) ur5 {law}: {time.perf_counter() - started:.2f} s "
              f"({'passed' if report.passed else 'failed'})", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--robots", default=",".join(CASES))
    parser.add_argument("--speed", action="store_true")
    args = parser.parse_args()
    if args.speed:
        speed(args.dt)
        return
    table = []
    for name in args.robots.split(","):
        table += rows_for(name, args.runs, args.seed, args.dt)
    print(markdown(table))


if __name__ == "__main__":
    main()
