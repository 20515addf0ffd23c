"""``nftsmc-pin info URDF``: a robot's joints, limits, masses and joint dynamics.

``nftsmc-pin info --robots`` lists the robots of example-robot-data by name: the fixed-base
arms the library takes as they are, then the others and why they are not arms.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..controllers.registry import LIBRARY_LAWS, law_class
from ..controllers.suited import DESIGNED
from ..exceptions import DefaultGainsWarning, InvalidInputError
from ..model.loader import load_model
from ..model.robots import (
    canonical_name,
    catalog,
    example_robot_data_dir,
    floating_base,
    robot_table,
)
from ..robust.defaults import suited_design
from .options import URDF_HELP, urdf_path

#: The longest reason ``--robots`` prints on a robot's line (--json has all of it).
REASON_CHARS = 110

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
    info = commands.add_parser("info", help="show a URDF model's joints, limits and masses; "
                                            "--robots: every robot by name")
    info.add_argument("urdf", nargs="?", help=f"the robot: {URDF_HELP}")
    info.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="lock this joint at its neutral position (repeatable)")
    info.add_argument("--robots", action="store_true",
                      help="list the robots of example-robot-data by name: the fixed-base "
                           "arms (joints, file), then the others and why they are not arms")
    info.add_argument("--gains", action="store_true",
                      help="also the gains each law takes on this robot when none is given "
                           "(designed for it: docs/any_urdf.md; a few seconds per law the "
                           "first time)")
    info.add_argument("--json", action="store_true", help="with --robots: a JSON list")
    info.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Print the model's table (the resolved path first for a robot's name), or the robots."""
    if args.robots:
        if args.urdf is not None or args.lock:
            raise InvalidInputError("info --robots lists every robot: give it no URDF and "
                                    "no --lock")
        print(json.dumps([i.to_dict() for i in robot_table()]) if args.json
              else robots_listing())
        return 0
    if args.urdf is None:
        raise InvalidInputError("info needs a URDF (a file or a robot's name such as ur5), or "
                                "--robots to list the robots")
    if args.json:
        raise InvalidInputError("info --json goes with --robots (the model's table is text)")
    path = urdf_path(args.urdf)
    model = load_model(path, lock_joints=args.lock)
    if path != args.urdf:
        print(f"{args.urdf}: {path}")
        name = canonical_name(args.urdf)
        what = None if name is None else floating_base(catalog()[name])
        if what is not None:
            print(f"note: {args.urdf} is a {what} whose base is not fixed; this model pins its "
                  "root link to the world")
    print(model_summary(model))
    if args.gains:
        print(default_gains_lines(model))
    return 0


def default_gains_lines(model: pin.Model) -> str:
    """The gains each library law takes on ``model`` when built without any, and why."""
    lines = ["default gains (a law built without gains; --gain NAME=VALUE overrides):"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DefaultGainsWarning)
        for name in LIBRARY_LAWS:
            law = law_class(name)(model)
            gains = ", ".join(f"{k} = {_gain_text(v)}" for k, v in law.gains.items())
            source = law.gains_source
            if source == DESIGNED:
                fit = suited_design(model, name).info.get("fit", {})
                source += f" (the default budget's share within the effort limits: " \
                          f"{100 * fit.get('share', 1.0):.0f} %)"
            lines.append(f"  {name:<16} {source}: {gains}")
    lines += [f"  note: {w.message}" for w in caught if issubclass(w.category, DefaultGainsWarning)]
    return "\n".join(lines)


def _gain_text(value) -> str:
    values = np.atleast_1d(np.asarray(value, dtype=object if value is None else float))
    if value is None or values.size == 1 or np.all(values == values.flat[0]):
        return "exact sign" if value is None else f"{float(values.flat[0]):.4g}"
    return "[" + ", ".join(f"{float(x):.4g}" for x in values) + "]"


def robots_listing() -> str:
    """``info --robots``: one line per robot, the fixed-base arms first."""
    table = robot_table()
    root = example_robot_data_dir()
    arms = [i for i in table if i.kind == "arm"]
    others = [i for i in table if i.kind == "refused"] + [i for i in table
                                                          if i.kind == "floating"]
    width = max(len(i.name) for i in table)
    lines = [f"{len(table)} robots of example-robot-data ({root}); a name works wherever a "
             "URDF is taken (--urdf ur5, urdf = \"ur5\" in a scenario file)",
             f"fixed-base arms, {len(arms)}: name, joints, file"]
    lines += [f"  {i.name:{width}}  {i.nv:2d} joints  {_relative(i.path, root)}"
              f"{_aliases(i)}" for i in arms]
    lines.append(f"not arms, {len(others)}: refused as they are, or a base that is not fixed "
                 "(its URDF loads pinned to the world)")
    lines += [f"  {i.name:{width}}  {_reason(i)}{_aliases(i)}" for i in others]
    return "\n".join(lines)


def _relative(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def _aliases(info) -> str:
    return f"  (also {', '.join(info.aliases)})" if info.aliases else ""


def _reason(info) -> str:
    """Why a robot is not an arm, in one short line."""
    if info.kind == "floating":
        return f"floating base ({info.what})"
    reason = " ".join(info.refusal.split()).split("; ")[0]  # what, not how to fix it
    if len(reason) > REASON_CHARS:
        reason = reason[: REASON_CHARS - 1].rstrip() + "…"
    hint = re.search(r"on the command line: ([^)]*)\)", info.refusal)
    return f"refused: {reason}" + (f"; lock it ({hint.group(1)})" if hint else "")
