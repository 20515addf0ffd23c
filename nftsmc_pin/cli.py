"""The ``nftsmc-pin`` command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import __version__
from ._validation import jsonable
from .exceptions import InvalidInputError, NftsmcError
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
    header = ("joint", "type", "nq", "nv", "position range", "velocity", "effort", "mass [kg]")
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
    return "\n".join(lines)


def _info(args: argparse.Namespace) -> int:
    model = load_model(args.urdf, lock_joints=args.lock)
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
    with show(args.urdf, q, lock_joints=args.lock, host=args.host,
              open_browser=args.open) as view:
        print(f"meshcat viewer at {view.url} (Ctrl-C to stop)", flush=True)
        _serve_until_interrupted()
    return 0


def _paper(args: argparse.Namespace) -> int:
    from ._processes import default_processes
    from .plots import paper_figures
    from .reproduction import format_table, run_paper, summarise

    progress = _Progress(enabled=not args.quiet)
    if not args.quiet:
        print(f"nftsmc-pin paper: NFTSMC, TSMC, SMC on the paper's arm, {args.duration:g} s at "
              f"dt = {args.dt:g} s ({args.substeps} RK4 step(s) per period)", file=sys.stderr)
    gains: dict[str, dict] = {}
    for item in args.gain:
        name, sep, pair = item.partition(":")
        if not sep or name not in ("NFTSMC", "TSMC", "SMC"):
            raise InvalidInputError(f"--gain takes CONTROLLER:NAME=VALUE with CONTROLLER one of "
                                    f"NFTSMC, TSMC, SMC; got {item!r}")
        gains.setdefault(name, {}).update(_key_values([pair], "--gain"))
    processes = args.processes or default_processes(len(args.controllers))
    results = run_paper(dt=args.dt, substeps=args.substeps, duration=args.duration,
                        arm=args.arm, gains=gains, controllers=tuple(args.controllers),
                        progress=progress, processes=processes)
    summary = summarise(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = [_write_json(out / "summary.json", summary)]
    for name, result in results.items():
        written.append(result.save(out / f"{name.lower()}.npz", compress=args.compress))
    if not args.no_figures:
        written += paper_figures(results, out)
    if args.html:
        from .paper import paper_urdf
        from .viewer import export_html

        for name, result in results.items():
            written.append(export_html(result, _html_path(args.html, name, len(results)),
                                       paper_urdf()))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print("Table II of the paper beside this run (IAE per joint, effort per joint):")
        print(format_table(summary))
        guard = summary["controllers"].get("TSMC", {}).get("guard_share")
        if guard is not None:
            print(f"TSMC singularity guard acted on {100 * guard:.3f} % of joint-steps")
        print(f"written to {out}/: " + ", ".join(p.name for p in written))
    if args.meshcat:
        from .paper import paper_urdf

        _replay_live(results, paper_urdf())
    return 0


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
        values[key] = int(value) if key in {"j", "seed", "random_seed"} and value else value
    return values


def _simulate(args: argparse.Namespace) -> int:
    from .metrics import metrics
    from .plots import paper_figures
    from .scenario import Scenario

    values = {}
    if args.scenario:
        scenario = Scenario.from_toml(args.scenario)
        values = {k: v for k, v in vars(scenario).items()}
    cli = {"urdf": args.urdf, "controller": args.controller, "duration": args.duration,
           "dt": args.dt, "substeps": args.substeps, "lock_joints": args.lock or None,
           "initial_error": args.initial_error, "actuator_limit": args.actuator_limit}
    values.update({k: v for k, v in cli.items() if v is not None})
    for section, pairs in (("gains", args.gain), ("reference", args.reference),
                           ("plant", args.plant), ("disturbance", args.disturbance),
                           ("friction", args.friction), ("noise", args.noise)):
        if pairs:
            values[section] = {**values.get(section, {}), **_key_values(pairs, f"--{section}")}
    if "urdf" not in values:
        raise InvalidInputError("simulate needs --urdf or a --scenario file naming one")
    scenario = Scenario.from_dict(values)
    progress = _Progress(enabled=not args.quiet)
    result = scenario.run(progress=lambda k, n: progress(scenario.controller, k, n))
    summary = jsonable({"settings": result.settings, "metrics": metrics(result).to_dict()})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = [_write_json(out / "summary.json", summary), result.save(out / "result.npz"),
               result.to_csv(out / "result.csv")]
    if not args.no_figures:
        written += paper_figures({scenario.controller: result}, out)
    if args.html:
        from .viewer import export_html

        written.append(export_html(result, args.html, scenario.urdf,
                                   lock_joints=scenario.lock_joints))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        m = summary["metrics"]
        print(f"{scenario.controller} on {Path(scenario.urdf).name}, {scenario.duration:g} s at "
              f"dt = {scenario.dt:g} s")
        for key in ("iae", "effort", "peak_torque", "convergence_time"):
            print(f"  {key:<17} {m[key]}")
        print(f"written to {out}/: " + ", ".join(p.name for p in written))
    if args.meshcat:
        _replay_live({scenario.controller: result}, scenario.urdf, scenario.lock_joints)
    return 0


def _tqdm_progress(label: str, quiet: bool):
    """A progress bar on stderr (tqdm) fed as ``update(done, total)``."""
    if quiet:
        return None
    from tqdm import tqdm

    bar = None

    def update(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, initial=done - 1, desc=label, file=sys.stderr, leave=True)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return update


def _montecarlo(args: argparse.Namespace) -> int:
    from .plots import plot_study_distributions
    from .study import monte_carlo

    out = Path(args.out)
    table = monte_carlo(args.scenario, controllers=args.controllers, n=args.runs,
                        seed=args.seed, engine=args.engine, workers=args.workers,
                        address=args.address, batch_size=args.batch_size, out=out,
                        resume=args.resume,
                        progress=_tqdm_progress(f"{args.engine} runs", args.quiet))
    summary = {"runs": args.runs, "seed": args.seed, "engine": args.engine,
               "controllers": table.summary()}
    written = [_write_json(out / "summary.json", summary), table.to_csv(out / "table.csv"),
               out / "runs.jsonl"]
    if not args.no_figures:
        written.append(plot_study_distributions(table, out / "distributions.png"))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"{'controller':<16} {'ok':>5} {'div.':>5} {'err.':>5} {'IAE median':>12} "
              f"{'IAE p90':>10} {'effort median':>14}")
        for name, entry in summary["controllers"].items():
            iae, effort = entry.get("iae", {}), entry.get("effort", {})
            print(f"{name:<16} {entry['ok']:>5} {entry['diverged']:>5} {entry['error']:>5} "
                  f"{iae.get('median', math.nan):>12.4g} {iae.get('p90', math.nan):>10.4g} "
                  f"{effort.get('median', math.nan):>14.4g}")
        print(f"written to {out}/: " + ", ".join(p.name for p in written))
    return 0


def _tune(args: argparse.Namespace) -> int:
    from .plots import plot_tuning_history
    from .study import Cost, tune

    bounds = {}
    for item in args.bound:
        name, sep, text = item.partition("=")
        parts = text.split(",")
        try:
            bounds[name] = (float(parts[0]), float(parts[1]))
            assert sep and len(parts) == 2
        except (ValueError, IndexError, AssertionError):
            raise InvalidInputError(f"--bound takes NAME=LOW,HIGH; got {item!r}") from None
    bar = None if args.quiet else _tqdm_progress("generations", False)
    result = tune(args.controller, args.scenario, bounds,
                  cost=Cost(iae=1.0, effort=args.weight_effort,
                            chattering=args.weight_chattering),
                  n_scenarios=args.scenarios, seed=args.seed, maxiter=args.maxiter,
                  popsize=args.popsize, engine=args.engine, workers=args.workers,
                  address=args.address,
                  callback=None if bar is None else lambda g, c: bar(g, args.maxiter))
    report = {"controller": args.controller, "bounds": bounds, "gains": result.gains,
              "cost": result.cost, "baseline_gains": result.baseline_gains,
              "baseline_cost": result.baseline_cost, "history": result.history,
              "evaluations": result.evaluations, "message": result.message}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = [_write_json(out / "tune.json", jsonable(report))]
    if not args.no_figures and result.history:
        written.append(plot_tuning_history(result.history, result.baseline_cost,
                                           out / "cost_history.png"))
    if args.json:
        print(json.dumps(jsonable(report), allow_nan=False))
    else:
        tuned = {k: result.gains[k] for k in bounds}
        print(f"{args.controller}: cost {result.baseline_cost:.6g} with the starting gains -> "
              f"{result.cost:.6g} with {tuned} ({result.evaluations} evaluations)")
        print(f"written to {out}/: " + ", ".join(p.name for p in written))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``nftsmc-pin`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog="nftsmc-pin",
        description="Robust sliding-mode torque control (NFTSMC, TSMC, SMC) on Pinocchio.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    info = commands.add_parser("info", help="show a URDF model's joints, limits and masses")
    info.add_argument("urdf", help="path of the URDF file")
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
                       choices=["NFTSMC", "TSMC", "SMC"], help="which controllers to run")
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
    sim.add_argument("--scenario", help="TOML file (see nftsmc_pin.scenario)")
    sim.add_argument("--urdf", help="robot URDF")
    sim.add_argument("--lock", action="append", metavar="JOINT", help="lock a joint (repeatable)")
    sim.add_argument("--controller", choices=["nftsmc", "smc", "tsmc", "computed_torque"])
    sim.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                     help="controller gain, e.g. --gain K=0.5 --gain k1=5,4")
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
    sim.add_argument("--actuator-limit", type=_parse_values, help="'urdf' or limits [N m]")
    sim.add_argument("--duration", type=_positive, help="simulated time [s] (default 5)")
    sim.add_argument("--dt", type=_positive, help="control period [s] (default 1e-3)")
    sim.add_argument("--substeps", type=_positive_int, help="RK4 steps per period (default 1)")
    _add_run_outputs(sim, "results/simulate", "the run", "")
    sim.set_defaults(handler=_simulate)

    view = commands.add_parser(
        "view", help="show a URDF's robot in a live 3-D viewer (meshcat)",
        description="Serve a meshcat scene of the robot at a configuration (neutral by "
                    "default) until Ctrl-C. Needs the extra nftsmc-pin[viz].")
    view.add_argument("urdf", help="path of the URDF file")
    view.add_argument("--q", type=_parse_values, metavar="Q1,Q2,...",
                      help="the configuration, one value per nq [rad or m] (default: neutral)")
    view.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="lock this joint at its neutral position (repeatable)")
    view.add_argument("--host", default="127.0.0.1",
                      help="address the viewer listens on (default 127.0.0.1: this machine "
                           "only; 0.0.0.0: every interface)")
    view.add_argument("--open", action="store_true", help="open it in the default browser")
    view.set_defaults(handler=_view)

    from .study.engines import ENGINES

    mc = commands.add_parser(
        "montecarlo", help="Monte Carlo study: every controller on sampled conditions",
        description="Run each controller on N samples of a study file (a scenario plus "
                    "[sample] ranges); each finished run is appended to OUT/runs.jsonl, so an "
                    "interrupted study continues with --resume.")
    mc.add_argument("--scenario", required=True, help="study TOML file")
    mc.add_argument("--runs", type=_positive_int, default=100, help="samples (default 100)")
    mc.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    mc.add_argument("--controllers", nargs="+", default=["nftsmc", "tsmc", "smc"],
                    choices=["nftsmc", "smc", "tsmc", "computed_torque"])
    mc.add_argument("--engine", choices=ENGINES, default="serial")
    mc.add_argument("--workers", type=_positive_int, help="processes / Dask workers")
    mc.add_argument("--address", help="Dask scheduler address (engine dask); default: a "
                                      "LocalCluster on this machine")
    mc.add_argument("--batch-size", type=_positive_int, default=128,
                    help="runs advanced together by the batched engine (default 128)")
    mc.add_argument("--resume", action="store_true", help="continue the study in --out")
    mc.add_argument("--out", default="results/montecarlo", help="output folder")
    mc.add_argument("--json", action="store_true", help="print only a JSON summary on stdout")
    mc.add_argument("--no-figures", action="store_true", help="skip the PNG figure")
    mc.add_argument("--quiet", action="store_true", help="no progress bar")
    mc.set_defaults(handler=_montecarlo)

    tn = commands.add_parser(
        "tune", help="tune a controller's gains over sampled scenarios",
        description="Differential evolution over --bound ranges, minimising the mean over "
                    "--scenarios samples of sum IAE + w_e sum effort + w_c sum chattering.")
    tn.add_argument("--scenario", required=True, help="study TOML file")
    tn.add_argument("--controller", required=True,
                    choices=["nftsmc", "smc", "tsmc", "computed_torque"])
    tn.add_argument("--bound", action="append", required=True, metavar="NAME=LOW,HIGH",
                    help="a tuned gain and its range (repeatable)")
    tn.add_argument("--scenarios", type=_positive_int, default=4, help="samples (default 4)")
    tn.add_argument("--seed", type=int, default=0)
    tn.add_argument("--maxiter", type=_positive_int, default=20, help="generations")
    tn.add_argument("--popsize", type=_positive_int, default=8, help="population factor")
    tn.add_argument("--weight-effort", type=float, default=0.0, help="w_e (default 0)")
    tn.add_argument("--weight-chattering", type=float, default=0.0, help="w_c (default 0)")
    tn.add_argument("--engine", choices=ENGINES, default="serial")
    tn.add_argument("--workers", type=_positive_int)
    tn.add_argument("--address")
    tn.add_argument("--out", default="results/tune", help="output folder")
    tn.add_argument("--json", action="store_true", help="print only a JSON object on stdout")
    tn.add_argument("--no-figures", action="store_true")
    tn.add_argument("--quiet", action="store_true")
    tn.set_defaults(handler=_tune)
    return parser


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


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1; got {text!r}")
    return value


def _show_warning(message, category, *_args, **_kwargs) -> None:
    print(f"nftsmc-pin: {category.__name__}: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse ``argv``, run the subcommand, map library errors to exit code 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning  # one plain line, without source paths
            return args.handler(args)
    except NftsmcError as exc:
        print(f"nftsmc-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
