"""The ``identify`` command: a robot's payload and friction from its logs, and a budget.

``nftsmc-pin identify --urdf ur5 --log run.csv [--log more.csv] --payload-frame tool0
[--friction] [--mass-scale] [--json] --out budget.json`` prints the estimates with their
intervals and writes them as JSON with the uncertainty budget they make
(:meth:`nftsmc_pin.Uncertainty.from_identification`), which ``nftsmc-pin design --budget``
reads. A log is a run saved by ``simulate`` (``result.npz``) or a CSV file with columns
``t``, ``q.<joint>``, optionally ``v.<joint>``, and ``tau.<joint>`` (docs/identification.md).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ..exceptions import InvalidInputError
from ..identification.estimate import identify
from ..model.cache import file_sha256
from ..model.dynamics import JOINT_FRICTION_SMOOTHING
from ..model.loader import load_model
from ..robust.budget import Uncertainty
from .options import URDF_HELP, add_overwrite, option_type, urdf_path
from .output import output_file, write_json

_INERTIA = {"auto": "auto", "yes": True, "no": False}
CONFIDENCE = option_type(float, lambda x: 0.5 <= x <= 0.9999, "must be between 0.5 and 0.9999")
WIDEN = option_type(float, lambda x: math.isfinite(x) and x >= 1, "must be a number >= 1")


def add(commands) -> None:
    """Register ``identify`` on the subcommands of ``nftsmc-pin``."""
    p = commands.add_parser(
        "identify", help="a robot's payload and friction from its logs, and the budget they make",
        description="Fit the payload at a frame (mass, centre of mass and, when the logs excite "
                    "it, its rotational inertia), optionally each joint's viscous and Coulomb "
                    "friction and a scale of the links' masses, by least squares on the "
                    "joint-torque regressor; print the estimates with their intervals and write "
                    "them with the uncertainty budget they make (for design --budget). A "
                    "parameter the logs cannot tell is refused, named. See "
                    "docs/identification.md.")
    p.add_argument("--urdf", required=True,
                   help=f"the robot without its payload: {URDF_HELP} (required)")
    p.add_argument("--lock", action="append", default=[], metavar="JOINT",
                   help="lock a joint at its neutral position (repeatable)")
    p.add_argument("--log", action="append", required=True, metavar="FILE",
                   help="a log: a run of simulate (result.npz) or a CSV file with columns t, "
                        "q.<joint>, optionally v.<joint>, and tau.<joint> (the commanded "
                        "torques), joints named as in the URDF (repeatable)")
    p.add_argument("--payload-frame", metavar="FRAME",
                   help="the frame the payload is fixed to (e.g. tool0); none: no payload")
    p.add_argument("--friction", action="store_true",
                   help="also fit each joint's viscous and Coulomb friction, "
                        "tau_f = -b v - F_c tanh(v / v_s)")
    p.add_argument("--mass-scale", action="store_true",
                   help="also fit one scale of every link's mass and inertia")
    p.add_argument("--inertia", choices=sorted(_INERTIA), default="auto",
                   help="fit the payload's rotational inertia: auto (when the logs tell it, "
                        "default), yes (refused if they cannot), no (a point mass)")
    p.add_argument("--smoothing", type=float, default=JOINT_FRICTION_SMOOTHING,
                   help=f"v_s of the friction law [rad/s] (default {JOINT_FRICTION_SMOOTHING:g})")
    p.add_argument("--window", type=int, metavar="SAMPLES",
                   help="the Savitzky-Golay filter's length, odd (default: from each log's "
                        "bandwidth)")
    p.add_argument("--confidence", type=CONFIDENCE, default=0.99,
                   help="the confidence of the intervals and of the budget (default 0.99)")
    p.add_argument("--widen", type=WIDEN, default=1.0,
                   help="the budget's ranges are the intervals times this (>= 1, default 1)")
    p.add_argument("--out", default="results/identify/budget.json",
                   help="where to write the estimates and the budget as JSON (default "
                        "results/identify/budget.json)")
    add_overwrite(p)
    p.add_argument("--json", action="store_true", help="print only the JSON on stdout")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``nftsmc-pin identify``."""
    out = output_file(args.out, "--out", overwrite=args.overwrite)  # before the work
    if args.payload_frame is None and not (args.friction or args.mass_scale):
        raise InvalidInputError("nothing to identify: give --payload-frame, --friction or "
                                "--mass-scale")
    args.urdf = urdf_path(args.urdf)
    model = load_model(args.urdf, lock_joints=tuple(args.lock))
    for log in args.log:
        if not Path(log).exists():
            raise InvalidInputError(f"--log {log}: no such file")
    found = identify(model, [Path(log) for log in args.log], args.payload_frame,
                     friction=args.friction, mass_scale=args.mass_scale,
                     inertia=_INERTIA[args.inertia], smoothing=args.smoothing,
                     window=args.window, confidence=args.confidence)
    budget = Uncertainty.from_identification(found, args.confidence, widen=args.widen)
    data = found.to_dict()
    data.update(urdf=str(Path(args.urdf).resolve()), lock_joints=list(args.lock),
                sha256=file_sha256(args.urdf), logs=[str(log) for log in args.log],
                widen=args.widen, budget=budget.to_dict())
    write_json(out, data, indent=1)
    if args.json:
        print(json.dumps(data, allow_nan=False))
    else:
        print(found.summary())
        if not args.friction:
            print("note: friction not identified (the URDF's is assumed): the budget has "
                  "none; add --friction, or give design --viscous/--coulomb")
        print(f"written to {out} (its budget: nftsmc-pin design --budget {out})")
    return 0
