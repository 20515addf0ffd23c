"""A URDF made ready for MuJoCo's compiler, with the inertials kept as written.

MuJoCo compiles URDF directly, but its defaults for URDF differ from its MJCF ones and
some would change the robot: this module rewrites the URDF text (never the file) so that

* a ``<mujoco><compiler .../></mujoco>`` element inside ``<robot>`` fixes the compiler
  options: inertias from ``<inertial>`` only (``inertiafromgeom="false"``), never
  rebalanced (``balanceinertia="false"``), no mass floor (``boundmass="0"``), an inertia
  floor only as small as MuJoCo's check needs (``boundinertia``, see
  :data:`POINT_MASS_FLOOR`), fixed links fused into their parent (``fusestatic="true"``:
  Pinocchio merges them the same way), visual geometry dropped and mesh paths kept whole
  (``strippath="false"``);
* ``<visual>`` elements are removed (MuJoCo cannot read COLLADA meshes and does not need
  them), and ``<collision>`` elements too unless contacts are wanted; with contacts, every
  mesh path is resolved by the library's one resolver
  (:func:`nftsmc_pin.model.mesh_paths.resolve_mesh`), confined to the robot's folders as
  the viewer's are: ``..``, an absolute path or a ``file://`` URL outside them is refused;
* locked joints become fixed joints whose origin includes the locked configuration, which
  is what Pinocchio's reduced model does.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..exceptions import (
    InvalidInputError,
    UnsafeMeshPathError,
    UnsupportedModelError,
    URDFModelError,
)
from ..model.mesh_paths import Roots, make_roots, resolve_mesh

#: The rotational inertia floor [kg m²] MuJoCo's compiler is given (``boundinertia``) so
#: that it accepts point masses (it refuses a moving body whose principal moments are not
#: above 1e-15). By default the plant writes the URDF's exact inertia back after compiling.
POINT_MASS_FLOOR = 1e-12

#: Mesh formats MuJoCo reads.
MESH_SUFFIXES = (".stl", ".obj", ".msh")

_COMPILER = {
    "angle": "radian",
    "inertiafromgeom": "false",
    "balanceinertia": "false",
    "boundmass": "0",
    "fusestatic": "true",
    "discardvisual": "true",
    "strippath": "false",
    "autolimits": "true",
}


def mujoco_urdf(text: str, path: Path, *, locked: dict[str, float], contacts: bool,
                inertia_floor: float) -> str:
    """The URDF ``text`` (of the file ``path``) rewritten for MuJoCo's compiler.

    Args:
        text: the URDF, already checked (well-formed, no DTD).
        path: its file, for relative and ``package://`` mesh paths.
        locked: joint name -> locked value (an angle [rad] or a position [m]).
        contacts: keep the collision geometry (meshes resolved) or drop it.
        inertia_floor: ``boundinertia`` [kg m²].

    Raises:
        UnsupportedModelError: a collision mesh MuJoCo cannot read or cannot be found.
    """
    root = ET.fromstring(text)
    roots = make_roots(path) if contacts else None  # the folders its meshes may come from
    for element in list(root):
        if element.tag in ("mujoco", "gazebo", "transmission"):
            root.remove(element)
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        for collision in link.findall("collision"):
            if not contacts:
                link.remove(collision)
                continue
            for mesh in collision.iter("mesh"):
                mesh.set("filename", str(_resolve_mesh(mesh.get("filename", ""), path, roots)))
    joints = {joint.get("name"): joint for joint in root.iter("joint")}
    for name, value in locked.items():
        _fix_joint(joints[name], value)
    extension = ET.Element("mujoco")
    ET.SubElement(extension, "compiler",
                  {**_COMPILER, "boundinertia": repr(float(inertia_floor))})
    root.insert(0, extension)
    return ET.tostring(root, encoding="unicode")


def _resolve_mesh(filename: str, urdf: Path, roots: Roots) -> Path:
    """The file of a URDF collision mesh, confined to ``roots`` (as the viewer's are).

    Raises:
        UnsafeMeshPathError: a path outside the robot's folders, or a refused spelling.
        UnsupportedModelError: a mesh MuJoCo cannot read or cannot find (with the way out:
            ``contacts=False`` drops the collision geometry).
    """
    try:
        path, _ = resolve_mesh(filename, roots, MESH_SUFFIXES, "MuJoCo")
    except UnsafeMeshPathError:
        raise
    except URDFModelError as exc:
        raise UnsupportedModelError(f"{urdf}: collision {exc}; use contacts=False to drop "
                                    "the collision geometry") from None
    return path


def _floats(text: str | None, default: tuple) -> np.ndarray:
    return np.array([float(x) for x in text.split()] if text else default, dtype=float)


def _fix_joint(joint: ET.Element, value: float) -> None:
    """Turn a revolute, continuous or prismatic joint into a fixed one at ``value``."""
    kind = joint.get("type")
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = _floats(origin.get("xyz"), (0.0, 0.0, 0.0))
    rotation = pin.rpy.rpyToMatrix(_floats(origin.get("rpy"), (0.0, 0.0, 0.0)))
    axis_element = joint.find("axis")
    axis = _floats(None if axis_element is None else axis_element.get("xyz"), (1.0, 0.0, 0.0))
    axis = axis / np.linalg.norm(axis)
    if kind in ("revolute", "continuous"):
        rotation = rotation @ pin.AngleAxis(value, axis).matrix()
    elif kind == "prismatic":
        xyz = xyz + rotation @ (value * axis)
    else:
        raise InvalidInputError(f"cannot lock joint {joint.get('name')!r} of type {kind!r}")
    joint.set("type", "fixed")
    origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    origin.set("rpy", " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(rotation)))


def locked_values(model: pin.Model, q_lock: np.ndarray, joint_ids) -> dict[str, float]:
    """Joint name -> scalar locked value (the angle of a continuous joint's (cos, sin))."""
    values = {}
    for joint_id in joint_ids:
        joint = model.joints[joint_id]
        block = q_lock[joint.idx_q: joint.idx_q + joint.nq]
        values[model.names[joint_id]] = (math.atan2(block[1], block[0]) if joint.nq == 2
                                         else float(block[0]))
    return values
