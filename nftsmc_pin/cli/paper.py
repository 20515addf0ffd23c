"""``nftsmc-pin paper``: rerun the paper's Section IV and set its Table II beside ours."""

from __future__ import annotations

import argparse
import json
import sys

from ..controllers.registry import display_name, gain_names, law_class
from ..exceptions import InvalidInputError, SimulationDivergedError
from ..paper import ARM_READINGS, paper_urdf, two_link_model
from ..processes import default_processes
from ..reproduction import PAPER_CONTROLLERS, format_table, run_paper, summarise
from ..sim.metrics import metrics
from . import view
from .compare import comparison_rows, split_gain, write_figures, write_rows
from .options import add_plant_engine, add_run_outputs, key_values, positive, positive_int
from .output import (
    Progress,
    check_viewer_outputs,
    diverged,
    html_path,
    output_file,
    output_folder,
    write_json,
    written_line,
)

#: The line after Table II: why ours differ, and where that is measured. The reproduction
#: report is in the project's source (docs/ is not installed with the package); the line
#: names its section and says the gist.
DIFFERENCES_LINE = ("Why ours differ from the paper's: NFTSMC's IAE is bounded below by its "
                    "switching gains with j = 2 (IAE2 >= 0.70 rad s), TSMC's effort chatters "
                    "unless dt < 4.4e-5 s; measured in the reproduction report, section 2 "
                    "'Investigating the differences' (docs/reproduction.md of the source, "
                    "not installed with the package)")


def add(commands) -> None:
    """Register ``paper`` on the subcommands of ``nftsmc-pin``."""
    names = list(PAPER_CONTROLLERS)
    paper = commands.add_parser(
        "paper", help="rerun the paper's Section IV and set its Table II beside ours",
        description="Simulate NFTSMC, TSMC and SMC with the gains of Section IV-B on "
                    "urdf/two_link.urdf (q0 = [pi/3, pi/3], v0 = 0, eq. 25, 20 s), print our "
                    "IAE and effort beside Table II, and write figures and data.")
    paper.add_argument("--dt", type=positive, default=1e-4,
                       help="control period and RK4 step [s] (default 1e-4: 10 kHz)")
    paper.add_argument("--substeps", type=positive_int, default=1,
                       help="RK4 steps per control period (default 1)")
    paper.add_argument("--duration", type=positive, default=20.0,
                       help="simulated time [s] (default 20, the paper's)")
    paper.add_argument("--arm", choices=list(ARM_READINGS), default="tip",
                       help="reading of Table I: tip masses (eq. 3, default), mid-link masses, "
                            "or uniform rods")
    paper.add_argument("--gain", action="append", default=[], metavar="CTRL:NAME=VALUE",
                       help="override one of the paper's gains, e.g. NFTSMC:K=0.4 (CTRL in any "
                            "case; CTRL.NAME=VALUE too, as in compare; repeatable; for "
                            "sensitivity studies)")
    paper.add_argument("--controllers", nargs="+", default=names, choices=names,
                       type=lambda law: _paper_name(law) or law,  # any case, as compare
                       help="which controllers to run (default: all three)")
    add_plant_engine(paper, "pinocchio")
    paper.add_argument("--processes", type=positive_int, metavar="N",
                       help="run the controllers in N processes, at most one each (default: "
                            "one per controller when more than one CPU is usable; 1: one "
                            "after the other in this process); results are the same")
    paper.add_argument("--compress", action="store_true",
                       help="deflate the .npz data (zlib level 1): about 20 %% smaller at "
                            "10 kHz, about 0.7 s more per run; by default every sample is "
                            "stored uncompressed")
    add_run_outputs(paper, "results/paper", "the runs",
                    " (FILE_<controller>.html each with several controllers)")
    paper.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the paper's controllers, print the table, write the data and figures."""
    gains = paper_gains(args.gain)
    out = output_folder(args.out, overwrite=args.overwrite)
    html = ([] if args.html is None else
            [output_file(str(html_path(args.html, name, len(args.controllers))), "--html",
                         args.html, overwrite=args.overwrite) for name in args.controllers])
    check_viewer_outputs(args, html)
    results = _simulate(args, gains, out)
    measured = {name: metrics(result) for name, result in results.items()}  # measured once
    summary = summarise(results, measured)
    written = _write(args, results, measured, summary, out, html)
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print("Table II of the paper beside this run (IAE per joint, effort per joint):")
        print(format_table(summary))
        print(DIFFERENCES_LINE)
        guard = summary["controllers"].get("TSMC", {}).get("guard_share")
        if guard is not None:
            print(f"TSMC singularity guard acted on {100 * guard:.3f} % of joint-steps")
        print(written_line(out, written))
    if args.meshcat:
        view.replay_live(results, paper_urdf())
    return 0


def _paper_name(law: str) -> str | None:
    """The paper's name of a law (NFTSMC, TSMC, SMC) given in any case; None: not one."""
    name = display_name(law)
    return name if name in PAPER_CONTROLLERS else None


def paper_gains(items: list[str]) -> dict[str, dict]:
    """``--gain CTRL:NAME=VALUE`` items as ``{CTRL: {NAME: value}}``, each gain checked.

    Raises:
        InvalidInputError: another form, an unknown controller or gain.
    """
    gains: dict[str, dict] = {}
    names = ", ".join(PAPER_CONTROLLERS)
    for item in items:
        law, gain, value = split_gain(item)  # compare's grammar: LAW:NAME=VALUE or LAW.NAME=
        name = _paper_name(law)
        if name is None:
            raise InvalidInputError(f"--gain takes CONTROLLER:NAME=VALUE with CONTROLLER one of "
                                    f"{names} (any case); got {item!r}")
        gains.setdefault(name, {}).update(key_values([f"{gain}={value}"], "--gain"))
        known = gain_names(law_class(PAPER_CONTROLLERS[name]))
        unknown = sorted(set(gains[name]) - set(known))
        if unknown:
            raise InvalidInputError(f"--gain {item}: {name} has no gain {unknown[0]!r}; its "
                                    f"gains: {', '.join(known)}")
    return gains


def _simulate(args: argparse.Namespace, gains: dict, out) -> dict:
    """The paper's runs, in parallel processes unless asked otherwise."""
    plant = _paper_plant(args)
    if not args.quiet:
        print(f"nftsmc-pin paper: {', '.join(args.controllers)} on the paper's arm, "
              f"{args.duration:g} s at dt = {args.dt:g} s ({_plant_line(args, plant)})",
              file=sys.stderr)
    try:
        processes = args.processes or default_processes(len(args.controllers))
        return run_paper(dt=args.dt, substeps=args.substeps, duration=args.duration,
                         arm=args.arm, gains=gains, controllers=tuple(args.controllers),
                         progress=Progress(enabled=not args.quiet), processes=processes,
                         **plant)
    except SimulationDivergedError as exc:
        name = exc.result.settings.get("controller", "run") if exc.result else "run"
        raise diverged(exc, out, f"{name.lower()}_diverged") from exc


def _write(args: argparse.Namespace, results: dict, measured: dict, summary: dict, out,
           html) -> list:
    """The summary, the runs' data, the figures and the HTML animations; what was written."""
    written = [write_json(out / "summary.json", summary),
               write_rows(out / "table.csv", comparison_rows(results, measured))]
    for name, result in results.items():
        written.append(result.save(out / f"{name.lower()}.npz", compress=args.compress))
    if not args.no_figures:
        written += write_figures(results, out)  # compare's: the four and the phase portraits
    if html:
        from ..viz.html import export_html

        for path, result in zip(html, results.values(), strict=True):
            written.append(export_html(result, path, paper_urdf()))
    return written


def _plant_line(args: argparse.Namespace, plant: dict) -> str:
    """Who simulates the arm: our RK4 on Pinocchio, or MuJoCo with its integrator."""
    if "plant" not in plant:
        return f"plant: our RK4 on Pinocchio, {args.substeps} step(s) per period"
    return (f"plant: MuJoCo, its {plant['plant'].integrator} integrator, {args.substeps} "
            "step(s) per period")


def _paper_plant(args: argparse.Namespace) -> dict:
    """``{"plant": MuJoCo plant of the arm}`` for ``--plant-engine mujoco``, else ``{}``."""
    if args.plant_engine != "mujoco":
        return {}
    from ..mujoco.plant import MujocoPlant  # the optional extra, where it is used

    return {"plant": MujocoPlant(paper_urdf()).with_inertias(two_link_model(args.arm))}
