"""Rerun the paper's Section IV on Pinocchio and set its Table II beside ours.

The setup is the paper's, as data in :mod:`nftsmc_pin.paper`: the arm of Table I
(``two_link.urdf``), the gains of Section IV-B, q0 = [π/3, π/3], v0 = 0, the reference of
eq. 25, 20 s. The paper gives no control rate or integrator; the defaults here, a 10 kHz
zero-order hold and RK4 at the same step, approximate its continuous-time simulation.
Nothing is tuned to land on the paper's numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pinocchio as pin

from .controllers import NFTSMC, SMC, TSMC
from .metrics import metrics
from .paper import (
    DURATION,
    NFTSMC_GAINS,
    Q0,
    SMC_GAINS,
    TABLE_II,
    TSMC_GAINS,
    V0,
    eq25_reference,
    paper_urdf,
    two_link_model,
)
from .simulate import Result, simulate

#: The three controllers of Section IV, in Table II's order, with the paper's gains.
PAPER_CONTROLLERS = {"NFTSMC": (NFTSMC, NFTSMC_GAINS), "TSMC": (TSMC, TSMC_GAINS),
                     "SMC": (SMC, SMC_GAINS)}

#: :func:`run_paper`'s control period (the paper states none; 10 kHz approximates its
#: continuous-time simulation, except for TSMC's boundary layer: docs/reproduction.md).
DEFAULT_DT = 1e-4  # [s]


def run_paper(
    *,
    dt: float = DEFAULT_DT,
    substeps: int = 1,
    duration: float = DURATION,
    arm: str = "tip",
    plant: pin.Model | None = None,
    gains: dict[str, dict] | None = None,
    controllers: tuple[str, ...] = tuple(PAPER_CONTROLLERS),
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[str, Result]:
    """Simulate the paper's three controllers on its arm; one Result per controller.

    Args:
        dt: control period [s] (and RK4 step, divided by ``substeps``).
        substeps: RK4 steps per control period.
        duration: simulated time [s] (the paper: 20 s).
        arm: the reading of Table I for both the controllers' nominal model and the plant
            (see :func:`nftsmc_pin.paper.two_link_model`; ``tip`` is eq. 3).
        plant: another plant than the arm (the controllers keep the arm's model).
        gains: per-controller overrides of the paper's gains, e.g. ``{"NFTSMC": {"K": 0.4}}``,
            for sensitivity studies.
        controllers: which of NFTSMC, TSMC, SMC to run.
        progress: called as ``progress(name, k, N)`` during each run.
    """
    nominal = two_link_model(arm)
    plant = nominal if plant is None else plant
    reference = eq25_reference()
    results = {}
    for name in controllers:
        cls, paper_gains = PAPER_CONTROLLERS[name]
        controller = cls(nominal, **{**paper_gains, **(gains or {}).get(name, {})})
        report = None if progress is None else (lambda k, n, name=name: progress(name, k, n))
        results[name] = simulate(plant, controller, reference, Q0, V0, duration, dt,
                                 substeps=substeps, progress=report)
        results[name].settings["arm"] = arm
    return results


def summarise(results: dict[str, Result]) -> dict:
    """The JSON object of ``nftsmc-pin paper --json``: settings, the paper's table, ours.

    ``{"settings": {...}, "paper": {name: {"iae": [j1, j2], "effort": [u1, u2]}},
    "controllers": {name: {"iae": [...], "effort": [...], ... every metric ...,
    "ratio_to_paper": {"iae": [...], "effort": [...]}}}}``.
    """
    first = next(iter(results.values()))
    settings = {key: first.settings[key] for key in ("dt", "substeps", "duration", "q0", "v0",
                                                     "arm")}
    settings.update(urdf=paper_urdf().name, reference="eq. 25", integrator="RK4",
                    control="zero-order hold at dt")
    controllers = {}
    for name, result in results.items():
        row = metrics(result).to_dict()
        row["gains"] = result.settings["gains"]
        for key in ("calls", "guard_hits"):
            if key in result.settings:
                row[key] = result.settings[key]
        if name in TABLE_II:
            row["ratio_to_paper"] = {
                key: [ours / theirs for ours, theirs in zip(row[key], TABLE_II[name][key],
                                                            strict=True)]
                for key in ("iae", "effort")
            }
        controllers[name] = row
    return {"settings": settings, "paper": TABLE_II, "controllers": controllers}


def format_table(summary: dict) -> str:
    """Our IAE and effort beside Table II, with the ratios ours / paper."""
    header = (f"{'controller':<10} {'metric':<14} {'paper':>22} {'ours':>22} {'ours/paper':>16}")
    lines = [header, "-" * len(header)]
    for name, row in summary["controllers"].items():
        paper = summary["paper"].get(name)
        for key, label in (("iae", "IAE [rad s]"), ("effort", "effort [N²m²s]")):
            ours = row[key]
            theirs = paper[key] if paper else [math.nan] * len(ours)
            ratio = [o / t for o, t in zip(ours, theirs, strict=True)]
            lines.append(f"{name:<10} {label:<14} {_pair(theirs):>22} {_pair(ours):>22} "
                         f"{_pair(ratio, '.2f'):>16}")
    return "\n".join(lines)


def _pair(values, spec: str = ".4g") -> str:
    return "  ".join(format(v, spec) for v in values)
