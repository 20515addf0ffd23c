r"""Physical checks of a robot description: what urdfdom accepts but no robot can be.

urdfdom parses numbers and structure; it accepts a negative mass, an inertia tensor with
a negative principal moment, a zero joint axis or an inverted position range, and
Pinocchio then builds a model whose dynamics are meaningless (a negative mass) or
undefined (a singular mass matrix). :func:`check_description` refuses them, naming the
link or joint and the value, before any simulation.

The rules, for a body of mass :math:`m` [kg] and rotational inertia :math:`I` about its
centre of mass [kg m²] with principal moments :math:`\lambda_1 \le \lambda_2 \le \lambda_3`:

.. math::

    m \ge 0, \qquad \lambda_1 \ge 0 \ \ (I \succeq 0), \qquad
    \lambda_1 + \lambda_2 \ge \lambda_3 \ \ \text{(triangle inequality)},

each up to a tolerance of :data:`INERTIA_RTOL` times the largest moment plus
:data:`INERTIA_ATOL` (robot files print their tensors with a few digits). The triangle
inequality holds for every rigid body because
:math:`\lambda_1 + \lambda_2 - \lambda_3 = 2 \int \rho\, z'^2 \, dV \ge 0` along the
third principal axis :math:`z'`.

The joint rules: a non-zero axis, lower <= upper position limit, and non-negative effort
and velocity limits, damping and friction. Finally the joint-space mass matrix
:math:`M(q_0)` at the neutral configuration must be positive definite: a joint whose
diagonal entry :math:`M_{ii}` is zero moves no mass and no inertia (its acceleration is
undefined), and a near-zero eigenvalue names the joint its eigenvector points at.
"""

from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..exceptions import ModelWarning, URDFModelError
from . import dynamics
from .dynamics import joint_of_dof as _joint_of_dof

#: Relative tolerance of the inertia checks, on the largest principal moment.
INERTIA_RTOL = 1e-5
#: Absolute tolerance of the inertia checks [kg m²].
INERTIA_ATOL = 1e-12
#: A joint-space mass matrix whose smallest eigenvalue is below this fraction of its
#: largest diagonal entry is singular.
MASS_MATRIX_RTOL = 1e-12

#: A joint axis shorter than this cannot be normalised (its squared norm underflows).
AXIS_MIN_NORM = 1e-12

_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass
class JointSpec:
    """What the URDF says of one joint (values None where absent or unparsable)."""

    name: str
    kind: str
    axis: tuple | None = None
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    damping: float | None = None
    friction: float | None = None
    mimic: dict | None = None
    parent: str | None = None
    child: str | None = None


@dataclass
class Description:
    """The links' inertial values and the joints of a URDF, as written in the file."""

    links: dict = field(default_factory=dict)  # name -> (mass, 3x3 inertia) or None
    joints: dict = field(default_factory=dict)  # name -> JointSpec


def _number(text) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def _vector(text) -> tuple | None:
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split())
    except ValueError:
        return None


def read_description(xml_text: str) -> Description:
    """The links' masses and inertias and the joints' attributes, from well-formed URDF text.

    The text must have passed :func:`nftsmc_pin.model.check_xml` (no DTD, no entities).
    Only the elements urdfdom reads are looked at: the first ``<inertial>`` of each
    ``<link>`` and the first ``<axis>``, ``<limit>``, ``<dynamics>``, ``<mimic>`` of each
    ``<joint>``, all direct children of ``<robot>``.
    """
    root = ET.fromstring(xml_text)
    description = Description()
    for link in root.findall("link"):
        inertial = link.find("inertial")
        values = None
        if inertial is not None:
            mass_element = inertial.find("mass")
            inertia_element = inertial.find("inertia")
            mass = None if mass_element is None else _number(mass_element.get("value"))
            moments = ([None] * 6 if inertia_element is None
                       else [_number(inertia_element.get(k)) for k in _INERTIA_KEYS])
            if mass is not None and None not in moments:
                xx, xy, xz, yy, yz, zz = moments
                values = (mass, np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        description.links[link.get("name")] = values
    for joint in root.findall("joint"):
        spec = JointSpec(name=joint.get("name"), kind=joint.get("type"))
        for key in ("parent", "child"):
            element = joint.find(key)
            if element is not None:
                setattr(spec, key, element.get("link"))
        axis = joint.find("axis")
        if axis is not None:
            spec.axis = _vector(axis.get("xyz"))
        limit = joint.find("limit")
        if limit is not None:
            for key in ("lower", "upper", "effort", "velocity"):
                setattr(spec, key, _number(limit.get(key)))
        dynamics = joint.find("dynamics")
        if dynamics is not None:
            spec.damping = _number(dynamics.get("damping"))
            spec.friction = _number(dynamics.get("friction"))
        mimic = joint.find("mimic")
        if mimic is not None:
            spec.mimic = dict(mimic.attrib)
        description.joints[spec.name] = spec
    return description


def principal_moments(inertia: np.ndarray) -> np.ndarray:
    """The eigenvalues of a symmetric 3x3 inertia tensor, ascending [kg m²]."""
    return np.linalg.eigvalsh(inertia)


def mass_problem(mass: float, inertia: np.ndarray) -> str | None:
    """Why the mass is not a body's, or a tensor not finite (always refused), or None."""
    if not math.isfinite(mass):
        return f"its mass is not finite ({mass!r} kg)"
    if mass < 0:
        return f"its mass is negative ({mass:g} kg); masses must be >= 0"
    if not np.isfinite(inertia).all():
        return f"its inertia tensor is not finite ({inertia.tolist()} kg m^2)"
    return None


def inertia_problem(inertia: np.ndarray) -> str | None:
    """Why a finite symmetric inertia tensor is no rigid body's, or None if it is one's."""
    moments = principal_moments(inertia)
    tolerance = INERTIA_RTOL * float(np.abs(moments).max()) + INERTIA_ATOL
    shown = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -tolerance:
        return (f"its inertia tensor is not positive semi-definite (principal moments "
                f"{shown} kg m^2: a negative moment)")
    if moments[0] + moments[1] < moments[2] - tolerance:
        return (f"its principal moments of inertia ({shown} kg m^2) break the triangle "
                f"inequality: {moments[2]:.6g} > {moments[0]:.6g} + {moments[1]:.6g}, which "
                "no rigid body has")
    return None


def check_description(description: Description, source: str | os.PathLike, *,
                      allow_nonphysical_inertia: bool = False) -> None:
    """Refuse non-physical links and ill-posed joints (see the module docstring).

    Args:
        description: from :func:`read_description`.
        source: the file, for the messages.
        allow_nonphysical_inertia: warn (:class:`~nftsmc_pin.exceptions.ModelWarning`)
            instead of refusing an inertia tensor that is not positive semi-definite or
            breaks the triangle inequality (many published robot files have one).
            A negative or non-finite mass is refused regardless.

    Raises:
        URDFModelError: the first problem found, naming the link or joint and the value.
    """
    for name, values in description.links.items():
        if values is None:
            continue
        mass, inertia = values
        problem = mass_problem(mass, inertia)
        if problem is not None:
            raise URDFModelError(f"{source}: link {name!r}: {problem}")
        problem = inertia_problem(inertia)
        if problem is None:
            continue
        if allow_nonphysical_inertia:
            warnings.warn(f"{source}: link {name!r}: {problem}; loaded anyway "
                          "(allow_nonphysical_inertia=True)", ModelWarning, stacklevel=4)
        else:
            raise URDFModelError(f"{source}: link {name!r}: {problem}; fix the file, or load "
                                 "it anyway with load_model(..., "
                                 "allow_nonphysical_inertia=True)")
    for spec in description.joints.values():
        where = f"{source}: joint {spec.name!r}"
        if spec.parent is not None and spec.parent == spec.child:
            raise URDFModelError(f"{where} connects link {spec.child!r} to itself")
        if (spec.kind in ("revolute", "continuous", "prismatic") and spec.axis is not None
                and len(spec.axis) == 3 and sum(a * a for a in spec.axis) < AXIS_MIN_NORM ** 2):
            shown = " ".join(f"{a:g}" for a in spec.axis)
            raise URDFModelError(f"{where} has a zero axis (<axis xyz=\"{shown}\">, norm < "
                                 f"{AXIS_MIN_NORM:g}): a {spec.kind} joint needs a direction "
                                 "to move along")
        if (spec.kind in ("revolute", "prismatic") and spec.lower is not None
                and spec.upper is not None and spec.lower > spec.upper):
            raise URDFModelError(f"{where} has an inverted position range: lower = "
                                 f"{spec.lower:g} > upper = {spec.upper:g}")
        for key, unit in (("effort", "N m or N"), ("velocity", "rad/s or m/s"),
                          ("damping", "N m s/rad or N s/m"), ("friction", "N m or N")):
            value = getattr(spec, key)
            if value is not None and value < 0:
                raise URDFModelError(f"{where}: its {key} must be >= 0 [{unit}]; got {value:g}")
    check_tree(description, source)


def check_tree(description: Description, source: str | os.PathLike) -> None:
    """Refuse joints that do not make a tree: a link with two parents, a kinematic loop.

    A URDF describes a tree (each link the child of at most one joint); Pinocchio reports
    a loop only as a body it cannot find.

    Raises:
        URDFModelError: naming the link and its joints, or the links of the loop.
    """
    parent_of: dict[str, str] = {}
    for spec in description.joints.values():
        if spec.child is None:
            continue
        if spec.child in parent_of:
            raise URDFModelError(
                f"{source}: link {spec.child!r} is the child of joints "
                f"{parent_of[spec.child]!r} and {spec.name!r}: a kinematic loop, which a URDF "
                "(a tree) cannot describe; remove one of the joints")
        parent_of[spec.child] = spec.name
    parents = {spec.child: spec.parent for spec in description.joints.values()
               if spec.child is not None}
    for start in parents:
        seen, link = [start], parents[start]
        while link in parents and link not in seen:
            seen.append(link)
            link = parents[link]
        if link in seen:
            loop = " -> ".join([*seen[seen.index(link):], link])
            raise URDFModelError(f"{source}: the joints make a loop ({loop}) with no root "
                                 "link; a URDF is a tree hanging from one root link")


def check_mimic(description: Description, model: pin.Model, source: str | os.PathLike) -> None:
    """Refuse a mimic joint still in ``model``: it would be simulated as an independent one.

    Pinocchio 4.1 reads ``<mimic>`` only when asked (``mimic=True``), and its ABA then
    refuses the model ("does not support Joint Mimic"); without it, the mimic joint is an
    ordinary actuated joint, which is a different robot. Locking it is the way on.

    Raises:
        URDFModelError: naming the joint, the joint it mimics, and how to lock it.
    """
    for spec in description.joints.values():
        if spec.mimic is None or not model.existJointName(spec.name):
            continue
        leader = spec.mimic.get("joint", "?")
        factor = spec.mimic.get("multiplier", "1")
        offset = spec.mimic.get("offset", "0")
        raise URDFModelError(
            f"{source}: joint {spec.name!r} mimics joint {leader!r} (q = {factor} "
            f"q_{leader} + {offset}); nftsmc-pin cannot simulate mimic joints (Pinocchio's "
            "ABA does not support them) and will not treat it as an independent actuated "
            f"joint. Lock it: load_model(path, lock_joints=[{spec.name!r}]) (held at its "
            f"neutral position) or lock_joints={{{spec.name!r}: value}}"
            f" (on the command line: --lock {spec.name})")


def check_friction_within_effort(model: pin.Model, source: str | os.PathLike) -> None:
    """Warn of each joint whose URDF Coulomb friction is at least its effort limit.

    The simulated plant applies that friction (``joint_dynamics``): no torque within the
    limit moves such a joint, so every law exceeds the limit as soon as it moves it
    (talos_left_arm's gripper: 1 N m of friction, 1 N m of effort). One
    :class:`~nftsmc_pin.exceptions.ModelWarning` per joint says how to go on.
    """
    effort, friction = np.asarray(model.effortLimit), np.asarray(model.friction)
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        for i in range(joint.idx_v, joint.idx_v + joint.nv):
            if 0 < effort[i] <= friction[i] and np.isfinite(effort[i]):
                name = model.names[joint_id]
                warnings.warn(
                    f"{source}: joint {name!r}: its Coulomb friction ({friction[i]:g}) is not "
                    f"below its effort limit ({effort[i]:g}): no torque within the limit moves "
                    f"it against that friction; lock it (lock_joints=[{name!r}], on the command "
                    f"line --lock {name}) or leave the joint dynamics out "
                    "(joint_dynamics=False)", ModelWarning, stacklevel=4)


def check_mass_matrix(model: pin.Model, source: str | os.PathLike) -> None:
    """Refuse a model whose mass matrix M(q0) at the neutral configuration is singular.

    Raises:
        URDFModelError: naming the joint with no inertia behind it (M_ii = 0), or the
            joint that the null direction of M moves most.
    """
    mass_matrix = dynamics.mass_matrix(model, model.createData(), pin.neutral(model))
    diagonal = np.diag(mass_matrix)
    scale = float(np.abs(diagonal).max()) if diagonal.size else 0.0
    tolerance = MASS_MATRIX_RTOL * scale
    for dof, value in enumerate(diagonal):
        if value <= tolerance:
            name = model.names[_joint_of_dof(model, dof)]
            if value > 0:
                _refuse_mass_spread(model, source, name, dof, value, diagonal)
            raise URDFModelError(
                f"{source}: joint {name!r} has no inertia behind it: the links it moves have "
                f"zero mass and zero inertia about its axis (M[{dof},{dof}] = {value:g} at the "
                "neutral configuration), so the mass matrix is singular and its acceleration "
                "undefined; give those links an <inertial>, or make the joint fixed or lock "
                "it (lock_joints)")
    eigenvalues, eigenvectors = np.linalg.eigh(mass_matrix)
    if eigenvalues[0] <= tolerance:
        dof = int(np.abs(eigenvectors[:, 0]).argmax())
        name = model.names[_joint_of_dof(model, dof)]
        raise URDFModelError(
            f"{source}: the mass matrix is singular at the neutral configuration (smallest "
            f"eigenvalue {eigenvalues[0]:g}, largest diagonal entry {scale:g}); its null "
            f"direction moves joint {name!r} most: some motion of the joints moves no mass")




def _link_name(model: pin.Model, joint_id: int) -> str:
    """The URDF link a Pinocchio body is (the child link of its joint)."""
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint == joint_id:
            return frame.name
    return model.names[joint_id]


def _refuse_mass_spread(model: pin.Model, source, name: str, dof: int, value: float,
                        diagonal: np.ndarray) -> None:
    r"""Refuse masses too far apart for double precision (1e300 kg and 1 kg), if that is why.

    A joint whose :math:`M_{ii} > 0` is still below :data:`MASS_MATRIX_RTOL` times the
    largest diagonal entry moves mass, but too little beside the heaviest body for the
    dynamics (:math:`M^{-1}`) to be computed in double precision: the message names the
    heaviest and the lightest body and their ratio. Returns when the masses are not that
    far apart (the caller's "no inertia behind it" is then the reason).
    """
    masses = {j: model.inertias[j].mass for j in range(1, model.njoints)}
    heavy = max(masses, key=masses.get)
    light = min((j for j in masses if masses[j] > 0), key=masses.get, default=None)
    if light is None or masses[heavy] * MASS_MATRIX_RTOL <= masses[light]:
        return
    top = int(np.argmax(diagonal))
    raise URDFModelError(
        f"{source}: link {_link_name(model, heavy)!r} ({masses[heavy]:.3g} kg) is "
        f"{masses[heavy] / masses[light]:.3g} times heavier than link "
        f"{_link_name(model, light)!r} ({masses[light]:.3g} kg), beyond what double "
        f"precision can hold in one mass matrix: joint {name!r}'s M[{dof},{dof}] = "
        f"{value:.3g} is {value / diagonal[top]:.3g} of M[{top},{top}] = {diagonal[top]:.3g} "
        f"(under {MASS_MATRIX_RTOL:g}), so its acceleration cannot be computed; check the "
        "<mass> values (and their units)")
