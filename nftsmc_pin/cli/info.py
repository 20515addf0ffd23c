"""``nftsmc-pin info URDF``: a robot's joints, limits, masses and joint dynamics."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pinocchio as pin

from ..model.loader import load_model
from .options import urdf_path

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



def add(commands) -> None:
    """Register ``info`` on the subcommands of ``nftsmc-pin``."""
    info = commands.add_parser("info", help="show a URDF model's joints, limits and masses")
    info.add_argument("urdf", help="path of the URDF file, or the name of an "
                                   "example-robot-data robot: ur5, panda, double_pendulum")
    info.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="lock this joint at its neutral position (repeatable)")
    info.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Print the model's table (the resolved path first for a robot's name)."""
    path = urdf_path(args.urdf)
    model = load_model(path, lock_joints=args.lock)
    if path != args.urdf:
        print(f"{args.urdf}: {path}")
    print(model_summary(model))
    return 0
