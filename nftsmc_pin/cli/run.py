"""``nftsmc-pin run``: a controller driving a robot in a fixed-rate loop with a safety layer.

``--robot sim:ROBOT`` is a :class:`~nftsmc_pin.robot.simulated.SimulatedRobot` of a URDF
(a file or a robot's name) in its own process; ``--robot module:Class`` a user's adapter
(:mod:`nftsmc_pin.robot.protocol`), built with the ``--robot-option`` pairs, its model
from ``--urdf``. Exit codes: ``nftsmc-pin``'s (:mod:`~nftsmc_pin.cli.app`: 0 done, 1 the
work failed, 2 invalid input, 130 Ctrl-C), and one of its own: 0 the run ended normally;
1 a safety stop (its reason in one line, as a diverged run's); 2 invalid input (nothing
started; an adapter of your own is closed); 3 the run crashed: the controller or the
run raised an exception (after the safe stop; its traceback is not printed, its type and
message are); 130 Ctrl-C (after the safe stop). Once the robot has given its first state,
the log is written whatever the end (a Ctrl-C while it is written waits for it: exit 130).

Ctrl-C (SIGINT) always stops a run safely, even in a process started with SIGINT ignored
(a shell's background job, ``command &`` in a script, is): ``run`` gives it Python's
default handler back, so that ``kill -INT`` stops the robot too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import threading

from ..checks import jsonable
from ..controllers.registry import law_label
from ..exceptions import InvalidInputError, RobotInterrupted
from ..robot.clock import request_realtime
from ..robot.loop import control_loop, sigint_blocked
from ..robot.protocol import load_robot
from ..robot.safety import Safety
from ..robot.simulated import Faults, SimulatedRobot
from ..sim.metrics import metrics
from ..study.scenario import Scenario
from .options import (
    URDF_HELP,
    add_overwrite,
    add_plant_engine,
    add_realtime,
    key_values,
    law_help,
    parse_values,
    positive,
    urdf_path,
)
from .output import one_line, output_folder, write_json, written_line
from .simulate import scenario_values

#: Exit codes of a run.
EXIT_OK, EXIT_STOPPED, EXIT_USAGE, EXIT_CRASHED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def add(commands) -> None:
    """Register ``run`` on the subcommands of ``nftsmc-pin``."""
    run_parser = commands.add_parser(
        "run", help="drive a robot (or a simulated one) in a fixed-rate loop with safety checks",
        description="A controller drives a robot at a fixed rate, every state and torque "
                    "checked (docs/robot.md). Exit 0: the run ended normally; 1: a safety "
                    "stop (its reason on stderr); 2: invalid input (nothing started); 3: the "
                    "run crashed (the controller raised; after the safe stop); 130: Ctrl-C "
                    "(after the safe stop). The log is written in --out for 0, 1, 3 and 130.")
    run_parser.add_argument("--robot", required=True, metavar="sim:ROBOT|module:Class",
                            help=f"sim:ROBOT, a simulated robot ({URDF_HELP}) in its own "
                                 "process; or module:Class, an adapter of your own")
    run_parser.add_argument("--urdf", help="the robot's URDF for an adapter of your own "
                                           "(sim:ROBOT names its own)")
    run_parser.add_argument("--robot-option", action="append", default=[], metavar="KEY=VALUE",
                            help="keyword arguments of module:Class (e.g. host=172.16.0.2)")
    _add_run_options(run_parser)
    add_plant_engine(run_parser, "pinocchio")
    run_parser.add_argument("--out", default="results/robot",
                            help="folder for the log and summary (default results/robot)")
    run_parser.add_argument("--json", action="store_true", help="print only a JSON object")
    run_parser.add_argument("--quiet", action="store_true", help="no notes on stderr")
    add_overwrite(run_parser)
    run_parser.set_defaults(handler=run)


def _add_run_options(parser) -> None:
    parser.add_argument("--controller", metavar="LAW",
                        help=law_help("the control law") + " (default nftsmc)")
    parser.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                        help="controller gain, e.g. --gain K=0.5")
    parser.add_argument("--gains-from", metavar="DESIGN_JSON",
                        help="controller and gains of a design (nftsmc-pin design --out)")
    parser.add_argument("--reference", action="append", default=[], metavar="KEY=VALUE",
                        help="as simulate's (default for sim: kind=inside; for an adapter of "
                             "your own: hold the robot's first state)")
    parser.add_argument("--initial-error", type=parse_values,
                        help="sim: the robot starts at q_ref(0) + this [rad] (default 0.1)")
    for name, what in (("--disturbance", "constant=, step=, ... [N m] (sim)"),
                       ("--friction", "viscous=, coulomb= (sim)"),
                       ("--noise", "q_std= [rad], v_std= [rad/s], seed= (sim: its sensors)"),
                       ("--fault", "stall_at=, die_at= [s], late_every=, late_by= [s] (sim)"),
                       ("--safety", "a check's level, torque|position|velocity|finite|stale|"
                                    "overrun=off|warn|stop, or position_margin=, "
                                    "velocity_margin=, stale_periods=, overrun_periods=")):
        parser.add_argument(name, action="append", default=[], metavar="KEY=VALUE", help=what)
    parser.add_argument("--duration", type=positive, default=5.0, help="how long [s]")
    parser.add_argument("--rate", type=positive, default=1000.0, help="control rate [Hz]")
    add_realtime(parser, "for the loop and the simulated robot (Linux, needs the right)")


#: ``simulate``'s scenario options that ``run`` has not, as not given (its --rate sets dt).
_NOT_GIVEN = {"scenario": None, "substeps": None, "lock": None, "actuator_limit": None,
              "allow_outside_limits": False, "plant": []}


def scenario_of(args: argparse.Namespace, urdf: str) -> Scenario:
    """The run's scenario: the robot, the law, the reference, the simulated plant's inputs.

    ``simulate``'s values (:func:`~nftsmc_pin.cli.simulate.scenario_values`), so that
    ``--gains-from`` runs the design's scenario but for what the options set (``--reference``,
    ``--initial-error``; dt and duration always, from ``--rate`` and ``--duration``).
    """
    shared = argparse.Namespace(**{**_NOT_GIVEN, **vars(args), "urdf": urdf,
                                   "dt": 1.0 / args.rate})
    return Scenario.from_dict(scenario_values(shared, "run", {}))


def run(args: argparse.Namespace) -> int:
    """Drive the robot; write the log and summary; the exit code of how it ended."""
    _heed_ctrl_c()
    simulated = args.robot.startswith("sim:")
    urdf = urdf_path(args.robot[4:] if simulated else _user_urdf(args))
    scenario = scenario_of(args, urdf)
    label = law_label(scenario.controller)
    out = output_folder(args.out, overwrite=args.overwrite)
    safety = _safety(args)
    robot = None if simulated else _user_robot(args)  # refused before any work if wrong
    try:
        prepared = scenario.prepare()
        reference = prepared.reference if simulated or args.reference else None
        robot = _simulated(args, prepared) if simulated else robot
        if args.realtime is not None:
            _note(args, f"real-time scheduling: {request_realtime(args.realtime)}")
    except BaseException:
        if robot is not None:
            robot.close()
        raise
    crash = None
    try:
        result = control_loop(robot, prepared.controller, reference, scenario.duration,
                              rate=args.rate, model=prepared.controller.model, safety=safety)
        code = EXIT_STOPPED if result.settings["stop"] else EXIT_OK
    except RobotInterrupted as exc:
        result, code = exc.result, EXIT_INTERRUPTED
    except Exception as exc:
        result = getattr(exc, "result", None)
        if result is None:
            raise  # before the run: nftsmc-pin's usual line and code
        crash, code = exc, EXIT_CRASHED
    try:
        with sigint_blocked():  # a Ctrl-C meanwhile acts once the log is written
            _report(args, out, result, scenario, label, code, crash)
    except KeyboardInterrupt:
        if code != EXIT_INTERRUPTED:
            raise  # nftsmc-pin's "interrupted (Ctrl-C)", exit 130
    return code


def _heed_ctrl_c() -> None:
    """SIGINT's default handler (KeyboardInterrupt) where this process was started ignoring it.

    A shell starts a background job with SIGINT ignored, and Python then leaves it so: a
    robot run there would not stop on ``kill -INT``.
    """
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) == signal.SIG_IGN):
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _report(args, out, result, scenario, label, code, crash) -> None:
    """Write the log and summary; print them, and the stop's or crash's one line."""
    result.settings["scenario"] = jsonable(dataclasses.asdict(scenario))
    summary = _summary(result)
    written = _write(out, result, summary)
    stop = result.settings["stop"]
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        _print(result, label, args, written, out)
    if crash is not None:
        what = f"failed: the run crashed: {type(crash).__name__}: {one_line(crash)}"
    elif stop:
        what = (f"interrupted (Ctrl-C): stopped safely at t = {stop['time']:.4g} s"
                if code == EXIT_INTERRUPTED else f"stopped: {stop['reason']}")
    else:
        return
    print(f"nftsmc-pin run: {what}; the run up to then is in {out / 'result.npz'}",
          file=sys.stderr)


def _safety(args) -> Safety:
    """The ``--safety`` pairs as a Safety, errors naming ``--safety``."""
    values = key_values(args.safety, "--safety")
    known = [field.name for field in dataclasses.fields(Safety)]
    unknown = [key for key in values if key not in known]
    if unknown:
        raise InvalidInputError(f"--safety {unknown[0]}: not a check or threshold (known: "
                                f"{', '.join(known)})")
    try:
        return Safety(**values)
    except InvalidInputError as exc:
        raise InvalidInputError(f"--safety {str(exc).removeprefix('Safety: ')}") from None


def _user_robot(args):
    """The adapter ``--robot module:Class`` built with the ``--robot-option`` pairs."""
    options = key_values(args.robot_option, "--robot-option")
    try:
        return load_robot(args.robot, **options)
    except TypeError as exc:
        raise InvalidInputError(f"--robot-option: {args.robot} refused the options "
                                f"{sorted(options)}: {exc}") from None


def _user_urdf(args) -> str:
    if not args.urdf:
        raise InvalidInputError(f"--robot {args.robot}: an adapter of your own needs --urdf "
                                "(the robot's URDF, for the controller and the limits)")
    return args.urdf


def _simulated(args, prepared) -> SimulatedRobot:
    faults = key_values(args.fault, "--fault")
    try:
        faults = Faults(**faults)
    except TypeError as exc:
        raise InvalidInputError(f"--fault: {exc}") from None
    return SimulatedRobot(prepared.plant, args.rate, q0=prepared.q0, v0=prepared.v0,
                          disturbance=prepared.disturbance, friction=prepared.friction,
                          noise=prepared.noise, faults=faults)


def _note(args, text: str) -> None:
    if not (args.quiet or args.json):
        print(f"nftsmc-pin run: {text}", file=sys.stderr)


def _summary(result) -> dict:
    settings = dict(result.settings)
    summary = {"stop": settings["stop"], "timing": dict(settings["timing"]),
               "safety": settings["safety"], "settings": settings}
    summary["timing"].pop("latency_histogram", None)
    if len(result.t):
        summary["metrics"] = metrics(result).to_dict()
    return jsonable(summary)


def _write(out, result, summary: dict) -> list:
    return [result.save(out / "result.npz"), result.to_csv(out / "result.csv"),
            write_json(out / "summary.json", summary)]


def _print(result, label: str, args, written, out) -> None:
    timing = result.settings["timing"]
    latency, late = timing["latency"], timing["arrival_late"]
    print(f"{label} on {args.robot}: {timing['periods']} periods at {args.rate:g} Hz")
    print(f"latency (state read to torque ready): p50 {latency['p50_us']} us, p99 "
          f"{latency['p99_us']} us, max {latency['max_us']} us "
          f"(p99 = {timing['share_of_period_p99']} of the period)")
    print(f"state arrival after its instant (jitter): p50 {late['p50_us']} us, p99 "
          f"{late['p99_us']} us, max {late['max_us']} us")
    print(f"deadline misses: {timing['deadline_misses']} (loop), {timing['robot_misses']} "
          f"(robot); states skipped {timing['skipped_states']}")
    counts = {k: v for k, v in result.settings["safety"]["counts"].items() if v}
    print(f"safety: {counts or 'no check saw a violation'}; "
          f"{result.settings['stop']['reason'] if result.settings['stop'] else 'ended normally'}")
    print(written_line(out, written))
