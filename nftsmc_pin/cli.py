"""The ``nftsmc-pin`` command line.

Every error is one line on stderr, ``nftsmc-pin COMMAND: error: ...``, and an exit code:
0 done; 1 the work failed (a run diverged: its record up to then is written to ``--out``;
every run of a study or of a tuning failed); 2 invalid input, or an output that cannot be
written (``--out`` and ``--html`` are checked before the work starts); 130 Ctrl-C. Warnings
print as one line each, once per cause.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import __version__
from ._cli_output import (
    Bar,
    WarningPrinter,
    cell,
    check_viewer_outputs,
    diverged,
    metrics_table,
    one_line,
    output_file,
    output_folder,
    tqdm_progress,
    written_line,
)
from ._validation import jsonable
from .exceptions import (
    InvalidInputError,
    NftsmcError,
    RunFailedError,
    SimulationDivergedError,
    URDFNotFoundError,
)
from .model import load_model

#: Pinocchio joint types by the URDF type they come from.
_JOINT_TYPES = {
    "JointModelRX": "revolute", "JointModelRY": "revolute", "JointModelRZ": "revolute",
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelRUBX": "continuous", "JointModelRUBY": "continuous",
    "JointModelRUBZ": "continuous", "JointModelRevoluteUnboundedUnaligned": "continuous",
    "JointModelPX": "prismatic", "JointModelPY": "prismatic", "JointModelPZ": "prismatic",
    "JointModelPrismaticUnaligned": "prismatic",
}


def _limit(value: float) -> str:
    """A limit for display: 0 or a non-finite value means urdfdom found no limit."""
    return "unlimited" if value == 0.0 or not math.isfinite(value) else f"{value:g}"


def _position_range(model: pin.Model, joint: pin.JointModel) -> str:
    if joint.nq != joint.nv:  # continuous joints store (cos, sin): no angle range
        return "unlimited"
    lower = model.lowerPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
    upper = model.upperPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
    if not (all(map(math.isfinite, lower)) and all(map(math.isfinite, upper))):
        return "unlimited"
    return ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(lower, upper, strict=True))


def model_summary(model: pin.Model) -> str:
    """A table of the model's joints and the masses they move, for ``nftsmc-pin info``."""
    header = ("joint", "type", "nq", "nv", "position range [rad|m]", "velocity [rad/s|m/s]",
              "effort [N m|N]", "mass [kg]")
    rows = []
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        kind = _JOINT_TYPES.get(joint.shortname(), joint.shortname().removeprefix("JointModel"))
        dofs = range(joint.idx_v, joint.idx_v + joint.nv)
        rows.append((
            model.names[joint_id], kind, str(joint.nq), str(joint.nv),
            _position_range(model, joint),
            ", ".join(_limit(model.velocityLimit[i]) for i in dofs),
            ", ".join(_limit(model.effortLimit[i]) for i in dofs),
            f"{model.inertias[joint_id].mass:g}",
        ))
    widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
    lines = [f"model {model.name!r}: nq = {model.nq}, nv = {model.nv}, "
             f"gravity = {model.gravity.linear.tolist()} m/s^2"]
    for row in [header, *rows]:
        cells = (cell.ljust(width) for cell, width in zip(row, widths, strict=True))
        lines.append("  ".join(cells).rstrip())
    moving = sum(model.inertias[i].mass for i in range(1, model.njoints))
    base = model.inertias[0].mass
    lines.append(f"moving mass {moving:g} kg (each joint's row: the links it carries directly); "
                 f"fixed base {base:g} kg; total {moving + base:g} kg")
    lines.append("velocity in rad/s or m/s, effort in N m or N; 'unlimited' where the URDF "
                 "gives no limit (urdfdom reports 0)")
    lines.extend(_joint_dynamics_lines(model))
    return "\n".join(lines)


def _joint_dynamics_lines(model: pin.Model) -> list[str]:
    """The URDF's <dynamics> per joint, and whether the plant applies them (it does)."""
    damping, friction = np.asarray(model.damping), np.asarray(model.friction)
    if not ((damping != 0).any() or (friction != 0).any()):
        return ["joint dynamics (URDF <dynamics> damping, friction): none declared"]
    lines = ["joint dynamics (URDF <dynamics>), applied by the simulated plant by default "
             "(simulate(..., joint_dynamics=False) leaves them out):"]
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        dofs = range(joint.idx_v, joint.idx_v + joint.nv)
        lines.append(f"  {model.names[joint_id]}: damping "
                     f"{', '.join(f'{damping[i]:g}' for i in dofs)} N m s/rad (or N s/m), "
                     f"Coulomb friction {', '.join(f'{friction[i]:g}' for i in dofs)} N m "
                     "(or N)")
    return lines


def _urdf_path(text: str) -> str:
    """A URDF argument: a path, or the name of an example-robot-data robot (``ur5``)."""
    from .robots import EXAMPLE_ROBOTS, example_robot_urdf

    if Path(text).exists():
        return text
    if text in EXAMPLE_ROBOTS:
        return str(example_robot_urdf(text))
    if "/" not in text and "." not in text:  # a name, not a path: say which names work
        raise URDFNotFoundError(f"URDF file not found: {text}, nor is it an "
                                f"example-robot-data name ({', '.join(EXAMPLE_ROBOTS)})")
    return text


def _info(args: argparse.Namespace) -> int:
    path = _urdf_path(args.urdf)
    model = load_model(path, lock_joints=args.lock)
    if path != args.urdf:
        print(f"{args.urdf}: {path}")
    print(model_summary(model))
    return 0


class _Progress:
    """Progress of long runs on stderr: a rewritten line on a terminal, a few lines otherwise."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self._last: dict[str, int] = {}

    def __call__(self, name: str, k: int, n: int) -> None:
        if not self.enabled:
            return
        percent = 100 * k // n
        step = 1 if self.tty else 25
        if percent // step == self._last.get(name, -1) // step and k < n:
            return
        self._last[name] = percent
        end = "\r" if self.tty and k < n else "\n"
        print(f"  {name}: {percent:3d} % of {n} steps", end=end, file=sys.stderr, flush=True)


def _write_json(path: Path, value) -> Path:
    path.write_text(json.dumps(value, indent=2, allow_nan=False) + "\n")
    return path


def _html_path(path: str, name: str, count: int) -> Path:
    """``--html FILE`` for one run; ``FILE_<controller>.html`` for each of several."""
    path = Path(path)
    if count == 1:
        return path
    return path.with_name(f"{path.stem}_{name.lower()}{path.suffix or '.html'}")


def _serve_until_interrupted() -> None:
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


def _replay_live(results: dict, urdf, lock_joints=()) -> None:
    """``--meshcat``: replay the runs in a live viewer once a browser connects; serve to Ctrl-C."""
    from .viewer import replay, show

    with show(urdf, lock_joints=lock_joints) as view:
        print(f"meshcat viewer at {view.url} : the replay starts when a browser opens it "
              "(Ctrl-C to stop)", file=sys.stderr, flush=True)
        try:
            view.wait_for_browser()
            for name, result in results.items():
                print(f"  replaying {name}", file=sys.stderr, flush=True)
                replay(result, None, viewer=view)
        except KeyboardInterrupt:
            return
        print("replay done; Ctrl-C to stop the viewer", file=sys.stderr, flush=True)
        _serve_until_interrupted()


def _view(args: argparse.Namespace) -> int:
    from .viewer import show

    q = None if args.q is None else np.atleast_1d(args.q)  # show() checks size and type
    with show(_urdf_path(args.urdf), q, lock_joints=args.lock, host=args.host,
              open_browser=args.open) as view:
        print(f"meshcat viewer at {view.url} (Ctrl-C to stop)", flush=True)
        _serve_until_interrupted()
    return 0


def _paper(args: argparse.Namespace) -> int:
    from ._processes import default_processes
    from .plots import paper_figures
    from .reproduction import PAPER_CONTROLLERS, format_table, run_paper, summarise
    from .scenario import gain_names

    gains: dict[str, dict] = {}
    for item in args.gain:
        name, sep, pair = item.partition(":")
        if not sep or name not in ("NFTSMC", "TSMC", "SMC"):
            raise InvalidInputError(f"--gain takes CONTROLLER:NAME=VALUE with CONTROLLER one of "
                                    f"NFTSMC, TSMC, SMC; got {item!r}")
        gains.setdefault(name, {}).update(_key_values([pair], "--gain"))
        known = gain_names(PAPER_CONTROLLERS[name][0])
        unknown = sorted(set(gains[name]) - set(known))
        if unknown:
            raise InvalidInputError(f"--gain {item}: {name} has no gain {unknown[0]!r}; its "
                                    f"gains: {', '.join(known)}")
    out = output_folder(args.out)
    html = ([] if not args.html else
            [output_file(str(_html_path(args.html, name, len(args.controllers))), "--html",
                          args.html) for name in args.controllers])
    check_viewer_outputs(args, html)
    progress = _Progress(enabled=not args.quiet)
    if not args.quiet:
        print(f"nftsmc-pin paper: {', '.join(args.controllers)} on the paper's arm, "
              f"{args.duration:g} s at dt = {args.dt:g} s ({args.substeps} RK4 step(s) per "
              "period)", file=sys.stderr)
    try:
        processes = args.processes or default_processes(len(args.controllers))
        results = run_paper(dt=args.dt, substeps=args.substeps, duration=args.duration,
                            arm=args.arm, gains=gains, controllers=tuple(args.controllers),
                            progress=progress, processes=processes, **_paper_plant(args))
    except SimulationDivergedError as exc:
        name = exc.result.settings.get("controller", "run") if exc.result else "run"
        raise diverged(exc, out, f"{name.lower()}_diverged") from exc
    summary = summarise(results)
    written = [_write_json(out / "summary.json", summary)]
    for name, result in results.items():
        written.append(result.save(out / f"{name.lower()}.npz", compress=args.compress))
    if not args.no_figures:
        written += paper_figures(results, out)
    if args.html:
        from .paper import paper_urdf
        from .viewer import export_html

        for path, result in zip(html, results.values(), strict=True):
            written.append(export_html(result, path, paper_urdf()))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print("Table II of the paper beside this run (IAE per joint, effort per joint):")
        print(format_table(summary))
        guard = summary["controllers"].get("TSMC", {}).get("guard_share")
        if guard is not None:
            print(f"TSMC singularity guard acted on {100 * guard:.3f} % of joint-steps")
        print(written_line(out, written))
    if args.meshcat:
        from .paper import paper_urdf

        _replay_live(results, paper_urdf())
    return 0


def _paper_plant(args: argparse.Namespace) -> dict:
    """``{"plant": MuJoCo plant of the arm}`` for ``--plant-engine mujoco``, else ``{}``."""
    if args.plant_engine != "mujoco":
        return {}
    from .mujoco_plant import MujocoPlant
    from .paper import paper_urdf, two_link_model

    return {"plant": MujocoPlant(paper_urdf()).with_inertias(two_link_model(args.arm))}


def _parse_values(text: str):
    """'1.5' -> 1.5; '1,2' -> [1.0, 2.0]; 'none' -> None; other words stay strings."""
    if text.lower() == "none":
        return None
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        return text
    return values[0] if len(values) == 1 else values


def _key_values(pairs: list[str], option: str) -> dict:
    values = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise InvalidInputError(f"{option} takes NAME=VALUE (VALUE a number or a comma "
                                    f"list); got {pair!r}")
        value = _parse_values(text)
        if key in _INTEGER_KEYS and value is not None:
            if not (isinstance(value, float) and value.is_integer()):
                raise InvalidInputError(f"{option} {pair}: {key} must be an integer (not "
                                        "rounded or truncated)")
            value = int(value)
        values[key] = value
    return values


#: Keys whose values are integers: the sign function's order and random seeds.
_INTEGER_KEYS = {"j", "seed", "random_seed"}


def _scenario_values(path: str, quiet: bool) -> dict:
    """A scenario file's values; a study file runs with each range at its midpoint (one note)."""
    from .scenario import Scenario, read_toml

    values = read_toml(path, "scenario")
    if "sample" not in values:
        return dict(vars(Scenario.from_dict(values, base=Path(path).parent)))
    from .study import Study
    from .study.samples import apply_sample

    study = Study.from_dict(values, base=Path(path).parent)
    middle = {name: (low + high) / 2 for name, (low, high) in study.ranges.items()}
    if not quiet:
        print(f"nftsmc-pin simulate: {path} is a study file: running its scenario with each "
              "[sample] range at its midpoint ("
              + ", ".join(f"{k} = {v:g}" for k, v in middle.items()) + ")", file=sys.stderr)
    return dict(vars(apply_sample(study.scenario, {"sample": 0, "seed": 0, **middle})))


def _simulate(args: argparse.Namespace) -> int:
    from .metrics import metrics
    from .plots import paper_figures
    from .scenario import Scenario

    values = _scenario_values(args.scenario, args.quiet) if args.scenario else {}
    if args.urdf is not None:
        args.urdf = _urdf_path(args.urdf)
    cli = {"urdf": args.urdf, "controller": args.controller, "duration": args.duration,
           "dt": args.dt, "substeps": args.substeps, "lock_joints": args.lock or None,
           "initial_error": args.initial_error, "actuator_limit": args.actuator_limit,
           "plant_engine": args.plant_engine}
    values.update({k: v for k, v in cli.items() if v is not None})
    if args.gains_from:  # a design's controller and gains (nftsmc-pin design)
        from .cli_design import gains_from

        values = gains_from(args.gains_from, values, args.controller)
    for section, option, pairs in (
            ("gains", "--gain", args.gain), ("reference", "--reference", args.reference),
            ("plant", "--plant", args.plant), ("disturbance", "--disturbance", args.disturbance),
            ("friction", "--friction", args.friction), ("noise", "--noise", args.noise)):
        if pairs:
            values[section] = {**values.get(section, {}), **_key_values(pairs, option)}
    if "urdf" not in values:
        raise InvalidInputError("simulate needs --urdf or a --scenario file naming one")
    scenario = Scenario.from_dict(values)
    out = output_folder(args.out)
    html = [output_file(args.html, "--html")] if args.html else []
    check_viewer_outputs(args, html)
    nominal = scenario.nominal_model()
    progress = _Progress(enabled=not args.quiet)
    try:
        result = scenario.run(progress=lambda k, n: progress(scenario.controller, k, n),
                              nominal=nominal)
    except SimulationDivergedError as exc:
        raise diverged(exc, out, "result") from exc
    run_metrics = metrics(result)
    summary = jsonable({"settings": result.settings, "metrics": run_metrics.to_dict()})
    written = [_write_json(out / "summary.json", summary), result.save(out / "result.npz"),
               result.to_csv(out / "result.csv")]
    if not args.no_figures:
        written += paper_figures({scenario.controller: result}, out)
    if html:
        from .viewer import export_html

        written.append(export_html(result, html[0], scenario.urdf,
                                   lock_joints=scenario.lock_joints))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"{result.settings['controller']} on {Path(scenario.urdf).name}: "
              f"{scenario.duration:g} s at dt = {scenario.dt:g} s "
              f"({result.settings['steps']} steps)")
        print(metrics_table(nominal, run_metrics))
        print(written_line(out, written))
    if args.meshcat:
        _replay_live({scenario.controller: result}, scenario.urdf, scenario.lock_joints)
    return 0


def _montecarlo(args: argparse.Namespace) -> int:
    from .plots import plot_study_distributions
    from .study import monte_carlo

    out = output_folder(args.out)
    study = args.scenario
    if args.plant_engine is not None:  # override the study file's plant engine
        from .study.montecarlo import Study

        study = Study.from_toml(args.scenario)
        study.scenario.plant_engine = args.plant_engine
    if args.gains_from:  # the design's controller runs with its gains
        from .cli_design import study_with_gains

        study = study_with_gains(study, args.gains_from)
    bar = tqdm_progress(f"{args.engine} runs", args.quiet)
    if bar is not None:  # on screen from the start, so that warnings print above it
        bar(0, args.runs * len(args.controllers))
    try:
        table = monte_carlo(study, controllers=args.controllers, n=args.runs,
                            seed=args.seed, engine=args.engine, workers=args.workers,
                            address=args.address, batch_size=args.batch_size, out=out,
                            resume=args.resume, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    summary = {"runs": args.runs, "seed": args.seed, "engine": args.engine,
               "controllers": table.summary()}
    written = [_write_json(out / "summary.json", summary), table.to_csv(out / "table.csv"),
               out / "runs.jsonl"]
    if not args.no_figures:
        written.append(plot_study_distributions(table, out / "distributions.png"))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"{args.runs} samples (seed {args.seed}); IAE and effort are sums over the "
              "joints, over the runs that finished (ok)")
        print(f"{'controller':<16} {'ok':>5} {'div.':>5} {'err.':>5} {'IAE median':>12} "
              f"{'IAE p90':>10} {'effort median':>16}")
        print(f"{'':<16} {'runs':>5} {'runs':>5} {'runs':>5} {'[rad s]':>12} {'[rad s]':>10} "
              f"{'[N^2 m^2 s]':>16}")
        for name, entry in summary["controllers"].items():
            iae, effort = entry.get("iae", {}), entry.get("effort", {})
            print(f"{name:<16} {entry['ok']:>5} {entry['diverged']:>5} {entry['error']:>5} "
                  f"{cell(iae.get('median'), 12)} {cell(iae.get('p90'), 10)} "
                  f"{cell(effort.get('median'), 16)}")
        print(written_line(out, written))
    if table.rows and not any(row["status"] == "ok" for row in table.rows):
        errors = [row.get("error") for row in table.rows if row.get("error")]
        raise RunFailedError(f"every one of the {len(table.rows)} runs failed (the table in "
                             f"{out} says why; the first: {errors[0] if errors else 'no message'})")
    return 0


def _tune(args: argparse.Namespace) -> int:
    from .plots import plot_tuning_history
    from .study import Cost, tune

    bounds = {}
    for item in args.bound:
        name, sep, text = item.partition("=")
        parts = text.split(",")
        try:
            if not (sep and name and len(parts) == 2):
                raise ValueError(item)
            bounds[name] = (float(parts[0]), float(parts[1]))
        except ValueError:
            raise InvalidInputError(f"--bound takes NAME=LOW,HIGH; got {item!r}") from None
    cost = Cost(iae=1.0, effort=args.weight_effort, chattering=args.weight_chattering)
    out = output_folder(args.out)
    bar = tqdm_progress("generations", args.quiet)
    if bar is not None:
        bar(0, args.maxiter)
    try:
        result = tune(args.controller, args.scenario, bounds, cost=cost,
                      n_scenarios=args.scenarios, seed=args.seed, maxiter=args.maxiter,
                      popsize=args.popsize, engine=args.engine, workers=args.workers,
                      address=args.address,
                      callback=None if bar is None else lambda g, c: bar(g, args.maxiter))
    finally:
        if bar is not None:  # differential evolution may stop before maxiter
            bar.close(stopped_early=True)
    report = {"controller": args.controller, "bounds": bounds, "gains": result.gains,
              "cost": result.cost, "baseline_gains": result.baseline_gains,
              "baseline_cost": result.baseline_cost, "history": result.history,
              "evaluations": result.evaluations, "generations": result.generations,
              "runs": result.runs, "failed_runs": result.failed_runs,
              "first_error": result.first_error, "message": result.message}
    written = [_write_json(out / "tune.json", jsonable(report))]
    if not args.no_figures and result.history:
        written.append(plot_tuning_history(result.history, result.baseline_cost,
                                           out / "cost_history.png"))
    if args.json:
        print(json.dumps(jsonable(report), allow_nan=False))
    else:
        tuned = ", ".join(f"{k} = {result.gains[k]:.4g}" for k in bounds)
        print(f"{args.controller}: cost J = sum IAE [rad s] + {args.weight_effort:g} sum effort "
              f"[N^2 m^2 s] + {args.weight_chattering:g} sum TV [N m/s], mean over "
              f"{args.scenarios} scenario(s)")
        print(f"  starting gains  J = {result.baseline_cost:.6g}")
        print(f"  tuned gains     J = {result.cost:.6g} with {tuned}")
        print(f"  {result.evaluations} evaluations over {result.generations} generation(s) "
              f"(of at most {args.maxiter}): {result.message}")
        if result.failed_runs:
            print(f"  {result.failed_runs} of {result.runs} runs failed and cost "
                  f"1e6 each; the first: {result.first_error}")
        print(written_line(out, written))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``nftsmc-pin`` and its subcommands."""
    parser = _Parser(
        prog="nftsmc-pin",
        description="Robust sliding-mode torque control (NFTSMC, TSMC, SMC) on Pinocchio.",
        epilog="Exit codes: 0 done, 1 the work failed (a run diverged, every run failed), "
               "2 invalid input or usage, 130 interrupted (Ctrl-C).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND",
                                     parser_class=_Parser)  # the same for subcommands
    info = commands.add_parser("info", help="show a URDF model's joints, limits and masses")
    info.add_argument("urdf", help="path of the URDF file, or the name of an "
                                   "example-robot-data robot: ur5, panda, double_pendulum")
    info.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="lock this joint at its neutral position (repeatable)")
    info.set_defaults(handler=_info)

    paper = commands.add_parser(
        "paper", help="rerun the paper's Section IV and set its Table II beside ours",
        description="Simulate NFTSMC, TSMC and SMC with the gains of Section IV-B on "
                    "urdf/two_link.urdf (q0 = [pi/3, pi/3], v0 = 0, eq. 25, 20 s), print our "
                    "IAE and effort beside Table II, and write figures and data.")
    paper.add_argument("--dt", type=_positive, default=1e-4,
                       help="control period and RK4 step [s] (default 1e-4: 10 kHz)")
    paper.add_argument("--substeps", type=_positive_int, default=1,
                       help="RK4 steps per control period (default 1)")
    paper.add_argument("--duration", type=_positive, default=20.0,
                       help="simulated time [s] (default 20, the paper's)")
    paper.add_argument("--arm", choices=["tip", "mid", "rod"], default="tip",
                       help="reading of Table I: tip masses (eq. 3, default), mid-link masses, "
                            "or uniform rods")
    paper.add_argument("--gain", action="append", default=[], metavar="CTRL:NAME=VALUE",
                       help="override one of the paper's gains, e.g. NFTSMC:K=0.4 (repeatable; "
                            "for sensitivity studies)")
    paper.add_argument("--controllers", nargs="+", default=["NFTSMC", "TSMC", "SMC"],
                       choices=["NFTSMC", "TSMC", "SMC"],
                       help="which controllers to run (default: all three)")
    _add_plant_engine(paper, "pinocchio")
    paper.add_argument("--processes", type=_positive_int, metavar="N",
                       help="run the controllers in N processes, at most one each (default: "
                            "one per controller when more than one CPU is usable; 1: one "
                            "after the other in this process); results are the same")
    paper.add_argument("--compress", action="store_true",
                       help="deflate the .npz data (zlib level 1): about 20 %% smaller at "
                            "10 kHz, about 0.7 s more per run; by default every sample is "
                            "stored uncompressed")
    _add_run_outputs(paper, "results/paper", "the runs",
                     " (FILE_<controller>.html each with several controllers)")
    paper.set_defaults(handler=_paper)

    sim = commands.add_parser(
        "simulate", help="simulate one controller on any URDF",
        description="Closed-loop run of one controller on any URDF, from options and/or a "
                    "TOML scenario (options win). Sections take NAME=VALUE pairs, VALUE a "
                    "number or a comma list (one per joint).")
    sim.add_argument("--scenario", help="TOML scenario file (see nftsmc_pin.scenario), or a "
                                        "study file, whose base scenario runs (default: none)")
    sim.add_argument("--urdf", help="robot URDF, or an example-robot-data name (ur5, panda, "
                                    "double_pendulum); required without --scenario")
    sim.add_argument("--lock", action="append", metavar="JOINT",
                     help="lock a joint at its neutral position (repeatable; default: none)")
    sim.add_argument("--controller", choices=["nftsmc", "smc", "tsmc", "computed_torque"],
                     help="the control law, with the paper's gains unless --gain (default "
                          "nftsmc)")
    sim.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                     help="controller gain, e.g. --gain K=0.5 --gain k1=5,4")
    sim.add_argument("--gains-from", metavar="DESIGN_JSON",
                     help="controller and gains of a design (nftsmc-pin design --out)")
    sim.add_argument("--reference", action="append", default=[], metavar="KEY=VALUE",
                     help="kind=sinusoid|quintic|hold, amplitude=, frequency=, offset=, phase=, "
                          "start=, goal=, move_time=")
    sim.add_argument("--plant", action="append", default=[], metavar="KEY=VALUE",
                     help="payload= [kg], payload_frame=, mass_scale=")
    sim.add_argument("--disturbance", action="append", default=[], metavar="KEY=VALUE",
                     help="constant=, step=, step_time=, sine=, sine_frequency=, random=, "
                          "random_seed= [N m, s, Hz]")
    sim.add_argument("--friction", action="append", default=[], metavar="KEY=VALUE",
                     help="viscous= [N m s/rad], coulomb= [N m]")
    sim.add_argument("--noise", action="append", default=[], metavar="KEY=VALUE",
                     help="q_std= [rad], v_std= [rad/s], seed=")
    sim.add_argument("--initial-error", type=_parse_values,
                     help="q0 = q_ref(0) + this [rad] (default 0.1)")
    sim.add_argument("--actuator-limit", type=_parse_values,
                     help="'urdf' (the URDF's effort limits) or limits [N m] (default: none)")
    sim.add_argument("--duration", type=_positive, help="simulated time [s] (default 5)")
    sim.add_argument("--dt", type=_positive, help="control period [s] (default 1e-3)")
    sim.add_argument("--substeps", type=_positive_int, help="RK4 steps per period (default 1)")
    _add_plant_engine(sim, None)
    _add_run_outputs(sim, "results/simulate", "the run", "")
    sim.set_defaults(handler=_simulate)

    view = commands.add_parser(
        "view", help="show a URDF's robot in a live 3-D viewer (meshcat)",
        description="Serve a meshcat scene of the robot at a configuration (neutral by "
                    "default) until Ctrl-C. Needs the extra nftsmc-pin[viz].")
    view.add_argument("urdf", help="path of the URDF file, or an example-robot-data name (ur5, "
                                   "panda, double_pendulum)")
    view.add_argument("--q", type=_parse_values, metavar="Q1,Q2,...",
                      help="the configuration, one value per nq [rad or m] (default: neutral)")
    view.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="lock this joint at its neutral position (repeatable)")
    view.add_argument("--host", default="127.0.0.1",
                      help="address the viewer listens on (default 127.0.0.1: this machine "
                           "only; 0.0.0.0: every interface)")
    view.add_argument("--open", action="store_true",
                      help="open it in the default browser (default: only print its address)")
    view.set_defaults(handler=_view)

    from .study.engines import ENGINES

    mc = commands.add_parser(
        "montecarlo", help="Monte Carlo study: every controller on sampled conditions",
        description="Run each controller on N samples of a study file (a scenario plus "
                    "[sample] ranges); each finished run is appended to OUT/runs.jsonl, so an "
                    "interrupted study continues with --resume.")
    mc.add_argument("--scenario", required=True, help="study TOML file (required)")
    mc.add_argument("--runs", type=_positive_int, default=100, help="samples (default 100)")
    mc.add_argument("--seed", type=_seed, default=0, help="seed of the samples (default 0)")
    mc.add_argument("--controllers", nargs="+", default=["nftsmc", "tsmc", "smc"],
                    choices=["nftsmc", "smc", "tsmc", "computed_torque"],
                    help="controllers run on every sample (default: nftsmc tsmc smc)")
    mc.add_argument("--engine", choices=ENGINES, default="auto",
                    help="where the runs go (default auto: batches the runs that can be "
                         "batched, in worker processes on several cores; said in one line)")
    mc.add_argument("--workers", type=_positive_int,
                    help="processes / Dask workers (default: the cores this process may use)")
    mc.add_argument("--address", help="Dask scheduler address (engine dask); default: a "
                                      "LocalCluster on this machine")
    mc.add_argument("--batch-size", type=_positive_int, default=128,
                    help="runs advanced together by the batched engine (default 128)")
    _add_plant_engine(mc, None)
    mc.add_argument("--resume", action="store_true",
                    help="continue the study in --out, running only its missing runs")
    mc.add_argument("--gains-from", metavar="DESIGN_JSON",
                    help="the design's controller runs with its gains (nftsmc-pin design "
                         "--out); default: the study file's gains")
    mc.add_argument("--out", default="results/montecarlo",
                    help="output folder (default results/montecarlo)")
    mc.add_argument("--json", action="store_true", help="print only a JSON summary on stdout")
    mc.add_argument("--no-figures", action="store_true", help="skip the PNG figure")
    mc.add_argument("--quiet", action="store_true", help="no progress bar")
    mc.set_defaults(handler=_montecarlo)

    tn = commands.add_parser(
        "tune", help="tune a controller's gains over sampled scenarios",
        description="Differential evolution over --bound ranges, minimising the mean over "
                    "--scenarios samples of sum IAE + w_e sum effort + w_c sum chattering.")
    tn.add_argument("--scenario", required=True, help="study TOML file (required)")
    tn.add_argument("--controller", required=True,
                    choices=["nftsmc", "smc", "tsmc", "computed_torque"],
                    help="the controller whose gains are tuned (required)")
    tn.add_argument("--bound", action="append", required=True, metavar="NAME=LOW,HIGH",
                    help="a tuned gain and its range (repeatable; at least one)")
    tn.add_argument("--scenarios", type=_positive_int, default=4,
                    help="samples the cost is averaged over (default 4)")
    tn.add_argument("--seed", type=_seed, default=0,
                    help="seed of the samples and of the optimiser (default 0)")
    tn.add_argument("--maxiter", type=_positive_int, default=20,
                    help="at most this many generations (default 20)")
    tn.add_argument("--popsize", type=_positive_int, default=8,
                    help="population factor: popsize x tuned gains per generation (default 8)")
    tn.add_argument("--weight-effort", type=_weight, default=0.0,
                    help="w_e >= 0, per N^2 m^2 s of effort (default 0)")
    tn.add_argument("--weight-chattering", type=_weight, default=0.0,
                    help="w_c >= 0, per N m/s of torque variation (default 0)")
    tn.add_argument("--engine", choices=ENGINES, default="serial",
                    help="where each generation's runs are computed (default serial)")
    tn.add_argument("--workers", type=_positive_int,
                    help="processes / Dask workers (default: the cores this process may use)")
    tn.add_argument("--address", help="Dask scheduler address (engine dask); default: a "
                                      "LocalCluster on this machine")
    tn.add_argument("--out", default="results/tune", help="output folder (default results/tune)")
    tn.add_argument("--json", action="store_true", help="print only a JSON object on stdout")
    tn.add_argument("--no-figures", action="store_true",
                    help="skip the PNG figure of the cost history")
    tn.add_argument("--quiet", action="store_true", help="no progress bar")
    tn.set_defaults(handler=_tune)

    from .cli_design import add_design_command

    add_design_command(commands)
    return parser


def _add_plant_engine(parser: argparse.ArgumentParser, default: str | None) -> None:
    """The ``--plant-engine`` option: who simulates the robot (docs/mujoco.md)."""
    where = "pinocchio" if default else "the scenario's plant_engine, else pinocchio"
    parser.add_argument("--plant-engine", choices=["pinocchio", "mujoco"], default=default,
                        help="simulate the robot with our RK4 on Pinocchio or with MuJoCo "
                             f"(extra nftsmc-pin[mujoco]; default {where})")


def _add_run_outputs(parser: argparse.ArgumentParser, out: str, runs: str, html_note: str):
    """The output options shared by ``paper`` and ``simulate``."""
    parser.add_argument("--out", default=out, help=f"folder for figures and data (default {out})")
    parser.add_argument("--json", action="store_true", help="print only a JSON object on stdout")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--html", metavar="FILE",
                        help="also write the 3-D animation as one self-contained HTML file"
                             f"{html_note} (needs nftsmc-pin[viz])")
    parser.add_argument("--meshcat", action="store_true",
                        help=f"then replay {runs} live in a meshcat viewer on 127.0.0.1 until "
                             "Ctrl-C (needs nftsmc-pin[viz])")


def _option_type(convert, accept, rule: str):
    """An argparse ``type``: ``convert(text)`` (float or int, never rounding) that ``accept``s.

    Its errors read "not a number: '..'" (or "not an integer") and "<rule>; got '..'".
    """
    noun = "a number" if convert is float else "an integer"

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"{rule}; got {text!r}")
        return value

    return parse


_positive = _option_type(float, lambda x: math.isfinite(x) and x > 0, "must be a positive number")
_positive_int = _option_type(int, lambda n: n >= 1, "must be an integer >= 1")
_seed = _option_type(int, lambda n: n >= 0, "a seed is an integer >= 0")
_weight = _option_type(float, lambda x: math.isfinite(x) and x >= 0,
                       "a weight is a finite number >= 0")


class _HelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the text already gives it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or action.default is argparse.SUPPRESS or action.nargs == 0
                or not action.option_strings or action.required):
            return text
        if action.default is None:
            return f"{text} (default: none)"
        if isinstance(action.default, list):
            default = " ".join(map(str, action.default)) or "none"
        else:
            default = action.default
        return f"{text} (default {default})"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (and exit code 2)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: Exit codes of :func:`main`.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse ``argv`` and run the subcommand; every error is one line on stderr.

    Returns:
        0 when done; 1 when the work failed (a run diverged, every run of a study failed);
        2 for invalid input or an output that cannot be written; 130 on Ctrl-C.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_OK
    printer = WarningPrinter()
    prefix = f"nftsmc-pin {args.command}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResourceWarning)  # for developers, not users
            warnings.showwarning = printer  # one line, once per cause
            try:
                return args.handler(args)
            finally:
                printer.repeats()
    except KeyboardInterrupt:
        hint = (f"; the finished runs are in {args.out}/runs.jsonl: continue with --resume"
                if args.command == "montecarlo" else "")
        start = "\n" if sys.stderr.isatty() else ""  # off the ^C and the progress line
        print(f"{start}{prefix}: interrupted (Ctrl-C){hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (RunFailedError, SimulationDivergedError) as exc:
        print(f"{prefix}: failed: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except NftsmcError as exc:
        print(f"{prefix}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # the reader of stdout went away (`| head`): not an error of ours
        with contextlib.suppress(OSError):  # no second complaint when Python flushes stdout
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:  # writing an output: full disk, permissions, a vanished folder
        where = f": {exc.filename}" if exc.filename else ""
        print(f"{prefix}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        Bar.active = None


if __name__ == "__main__":
    sys.exit(main())
