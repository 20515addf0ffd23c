"""The ``nftsmc-pin`` command line."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import pinocchio as pin

from . import __version__
from .exceptions import NftsmcError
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse ``argv``, run the subcommand, map library errors to exit code 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.handler(args)
    except NftsmcError as exc:
        print(f"nftsmc-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
