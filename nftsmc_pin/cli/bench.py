"""``nftsmc-pin bench``: is this machine ready to run a controller at a given rate?

Times the law's ``compute`` on the states of a closed-loop run of the robot
(:func:`~nftsmc_pin.robot.bench.bench_controller`) and prints its latency percentiles and
the share of the period they use.
"""

from __future__ import annotations

import argparse
import json

from ..checks import jsonable
from ..controllers.registry import law_label
from ..robot.bench import bench_controller
from ..robot.clock import request_realtime
from ..study.scenario import Scenario
from .options import (
    URDF_HELP,
    add_realtime,
    key_values,
    law_help,
    positive,
    positive_int,
    urdf_path,
)


def add(commands) -> None:
    """Register ``bench`` on the subcommands of ``nftsmc-pin``."""
    parser = commands.add_parser(
        "bench", help="time a controller's compute: is this machine ready for a rate?",
        description="Latency percentiles of the law's compute on the states of a run of the "
                    "robot, and the share of the control period they use.")
    parser.add_argument("--urdf", required=True, help=f"the robot: {URDF_HELP}")
    parser.add_argument("--controller", default="nftsmc", metavar="LAW",
                        help=law_help("the control law"))
    parser.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                        help="controller gain, e.g. --gain K=0.5")
    parser.add_argument("--rate", type=positive, default=1000.0, help="control rate [Hz]")
    parser.add_argument("--calls", type=positive_int, default=20000,
                        help="calls of compute timed (>= 100)")
    add_realtime(parser, "first")
    parser.add_argument("--json", action="store_true", help="print only a JSON object")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Time the law; print the percentiles and the verdict."""
    scenario = Scenario.from_dict({"urdf": urdf_path(args.urdf), "controller": args.controller,
                                   "gains": key_values(args.gain, "--gain"),
                                   "dt": 1.0 / args.rate})
    prepared = scenario.prepare()
    realtime = None if args.realtime is None else request_realtime(args.realtime)
    report = bench_controller(prepared.controller, prepared.reference, prepared.q0,
                              prepared.v0, rate=args.rate, calls=max(args.calls, 100),
                              plant=prepared.controller.model)
    report["realtime"] = realtime
    if args.json:
        report = dict(report)
        report.pop("histogram")
        print(json.dumps(jsonable(report), allow_nan=False))
        return 0
    share = report["share_of_period"]
    print(f"{law_label(args.controller)}.compute on {prepared.controller.model.name}, "
          f"{report['calls']} calls (period {report['period_us']:g} us at {args.rate:g} Hz"
          f"{'; ' + realtime if realtime else ''}):")
    print(f"  p50 {report['p50_us']} us, p99 {report['p99_us']} us, p99.9 "
          f"{report['p99_9_us']} us, max {report['max_us']} us")
    print(f"  share of the period: p50 {share['p50']:.2%}, p99 {share['p99']:.2%}, "
          f"max {share['max']:.2%}")
    verdict = ("ready: p99.9 below half the period (the loop and the robot need the rest)"
               if report["ready"] else "not ready: p99.9 above half the period; a lower "
               "--rate, --realtime, or a quieter machine")
    print(f"  {verdict}")
    return 0
