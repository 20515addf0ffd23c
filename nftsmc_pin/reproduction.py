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

from .controllers.registry import law_class, make_controller
from .exceptions import InvalidInputError
from .paper import (
    DURATION,
    PAPER_GAINS,
    Q0,
    TABLE_II,
    V0,
    eq25_reference,
    paper_urdf,
    two_link_model,
)
from .processes import run_jobs
from .sim.loop import simulate
from .sim.metrics import metrics
from .sim.result import Result

#: The three controllers of Section IV by the names their results carry, in Table II's
#: order: the laws (of the registry) the paper's gains are for.
PAPER_CONTROLLERS = {law_class(key).name: key for key in PAPER_GAINS}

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
    processes: int = 1,
) -> dict[str, Result]:
    """Simulate the paper's three controllers on its arm; one Result per controller.

    With ``processes`` > 1 the runs go to that many child processes (at most one per
    controller): forked on Linux, so that they inherit the loaded kernels instead of paying
    numba's start-up again. Each run is the same call with the same arguments as in the
    serial loop, so the results are bit for bit the serial ones; warnings and progress are
    relayed, and a run that fails is run again here so that its genuine exception is raised.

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
        processes: how many processes run the controllers (1: this one, serially).

    Raises:
        InvalidInputError: an unknown or repeated controller, or ``processes`` not an
            integer >= 1.
    """
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
        raise InvalidInputError(f"processes must be an integer >= 1; got {processes!r}")
    unknown = [name for name in controllers if name not in PAPER_CONTROLLERS]
    if unknown:
        raise InvalidInputError(f"controllers must be among {tuple(PAPER_CONTROLLERS)}; got "
                                f"{unknown}")
    if len(set(controllers)) != len(controllers):
        raise InvalidInputError(f"controllers must not repeat; got {list(controllers)}")
    if processes > 1 and len(controllers) > 1:
        # Check the gains and load the compiled kernels here, by making the controllers
        # (cheap), so that forked children inherit the kernels; each child then makes and
        # runs its own controller.
        nominal = two_link_model(arm)
        for name in controllers:
            _make_controller(nominal, name, gains)
        options = {"dt": dt, "substeps": substeps, "duration": duration, "arm": arm,
                   "plant": plant, "gains": gains}
        jobs = [(name, _run_one, (name, options)) for name in controllers]
        return run_jobs(jobs, processes, progress)
    nominal = two_link_model(arm)
    plant = nominal if plant is None else plant
    reference = eq25_reference()
    results = {}
    for name in controllers:
        controller = _make_controller(nominal, name, gains)
        report = None if progress is None else (lambda k, n, name=name: progress(name, k, n))
        results[name] = simulate(plant, controller, reference, Q0, V0, duration, dt,
                                 substeps=substeps, progress=report)
        results[name].settings["arm"] = arm
    return results


def _make_controller(nominal: pin.Model, name: str, gains: dict[str, dict] | None):
    """Controller ``name`` on ``nominal`` with the paper's gains and the overrides ``gains``."""
    key = PAPER_CONTROLLERS[name]
    return make_controller(key, nominal, {**PAPER_GAINS[key], **(gains or {}).get(name, {})})


def _run_one(name: str, options: dict, progress: Callable[[int, int], None] | None = None):
    """One controller's run of :func:`run_paper` (a child process's job), its Result."""
    report = None if progress is None else (lambda _name, k, n: progress(k, n))
    return run_paper(controllers=(name,), progress=report, **options)[name]


def summarise(results: dict[str, Result], measured: dict | None = None) -> dict:
    """The JSON object of ``nftsmc-pin paper --json``: settings, the paper's table, ours.

    ``measured``: the runs' :class:`~nftsmc_pin.sim.metrics.Metrics` by name, when already
    computed (else computed here).

    ``{"settings": {...}, "paper": {name: {"iae": [j1, j2], "effort": [u1, u2]}},
    "controllers": {name: {"iae": [...], "effort": [...], ... every metric ...,
    "ratio_to_paper": {"iae": [...], "effort": [...]}}}}``. The settings name the plant
    that simulated the arm, ``plant_engine`` (``pinocchio``: our RK4; ``mujoco``: MuJoCo,
    its options under ``mujoco``), and its ``integrator``.
    """
    first = next(iter(results.values()))
    settings = {key: first.settings[key] for key in ("dt", "substeps", "duration", "q0", "v0",
                                                     "arm")}
    engine = first.settings.get("plant_engine", "pinocchio")
    mujoco = first.settings.get("mujoco") or {}
    settings.update(urdf=paper_urdf().name, reference="eq. 25", plant_engine=engine,
                    integrator=(f"MuJoCo {mujoco.get('integrator', 'RK4')}"
                                if engine == "mujoco" else "RK4"),
                    control="zero-order hold at dt")
    if mujoco:
        settings["mujoco"] = mujoco
    controllers = {}
    for name, result in results.items():
        row = (metrics(result) if measured is None else measured[name]).to_dict()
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
