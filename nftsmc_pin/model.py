"""Loading fixed-base manipulator models from URDF files.

:func:`load_model` turns any URDF into a :class:`pinocchio.Model` and reports every
failure as an error of the library's hierarchy that names the file and the reason:
a missing file, malformed XML, a URDF that urdfdom rejects (its reason, which urdfdom
only prints on the process's standard error, is captured and put in the message), a
floating base, or a model with nothing to actuate.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from xml.parsers import expat

import numpy as np
import pinocchio as pin

from ._validation import as_vector
from .exceptions import (
    InvalidInputError,
    UnsupportedModelError,
    URDFModelError,
    URDFNotFoundError,
    URDFParseError,
)

#: Pinocchio joint types that give a robot a free or planar base: not actuated joints.
_UNACTUATED_BASE_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar")


def load_model(
    path: str | os.PathLike,
    *,
    lock_joints: Iterable[str] | Mapping[str, float | Iterable[float]] = (),
    gravity: Iterable[float] | None = None,
    floating_base: bool = False,
) -> pin.Model:
    """Build a fixed-base Pinocchio model from a URDF file.

    Args:
        path: the URDF file. Mesh paths inside it are not read here.
        lock_joints: joints to remove from the model by locking them (Pinocchio's
            reduced model), e.g. the Panda's fingers. A sequence of joint names locks
            them at their neutral configuration; a mapping ``{name: value}`` locks each
            at the given configuration value(s) [rad or m].
        gravity: the gravity vector in the world frame [m/s^2]; Pinocchio's default is
            (0, 0, -9.81).
        floating_base: accepted only as ``False``: the controllers need every degree of
            freedom actuated, so floating-base robots are refused with a clear error.

    Returns:
        The model, with ``nv >= 1`` actuated degrees of freedom.

    Raises:
        URDFNotFoundError: ``path`` does not exist or is not a file.
        URDFParseError: the file is not well-formed XML, or declares a DTD or entities
            (refused so that an untrusted URDF cannot pull in other files).
        URDFModelError: urdfdom/Pinocchio rejects the robot description (the reason is
            in the message).
        UnsupportedModelError: a floating or planar base, or no actuated joint left.
        InvalidInputError: an unknown joint to lock, or a bad gravity vector.
    """
    if floating_base:
        raise UnsupportedModelError(
            "floating-base models are not supported: nftsmc-pin controls fixed-base "
            "manipulators whose every joint is actuated; load the URDF with its base "
            "fixed to the world (floating_base=False)"
        )
    path = Path(path)
    xml_text = _read_urdf_text(path)
    model = _build_model(xml_text, path)
    _check_fixed_base(model, path)
    if lock_joints:
        model = _lock(model, lock_joints)
    if model.nv == 0:
        raise UnsupportedModelError(
            f"{path}: the model has no actuated joint (nv = 0) once fixed and locked "
            "joints are removed; nftsmc-pin needs at least one revolute, continuous or "
            "prismatic joint"
        )
    if gravity is not None:
        model.gravity.linear = as_vector("gravity", gravity, 3)
    return model


def _read_urdf_text(path: Path) -> str:
    if not path.exists():
        raise URDFNotFoundError(f"URDF file not found: {path}")
    if not path.is_file():
        raise URDFNotFoundError(f"URDF path is not a file: {path}")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise URDFParseError(f"{path}: not UTF-8 text ({exc})") from exc
    check_xml(text, path)
    return text


def check_xml(text: str, source: str | os.PathLike = "<string>") -> None:
    """Check that ``text`` is well-formed XML with a ``<robot>`` root and no DTD.

    Document type declarations are refused outright: they are how XML entities are
    declared, and entities are how an untrusted file reads other files (external
    entities) or exhausts memory (entity expansion). URDF never needs them.

    Raises:
        URDFParseError: malformed XML, a DTD or entity declaration, or another root.
    """

    def refuse_dtd(*_args):
        raise URDFParseError(
            f"{source}: XML document type declarations (<!DOCTYPE ...>) and entities are "
            "not allowed in a URDF (they could read other files)"
        )

    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = refuse_dtd
    parser.EntityDeclHandler = refuse_dtd
    parser.ExternalEntityRefHandler = refuse_dtd
    root_tag: list[str] = []

    def remember_root(name, _attributes):
        if not root_tag:
            root_tag.append(name)

    parser.StartElementHandler = remember_root
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise URDFParseError(
            f"{source}: malformed XML at line {exc.lineno}, column {exc.offset}: "
            f"{expat.ErrorString(exc.code)}"
        ) from exc
    if root_tag[0] != "robot":
        raise URDFParseError(f"{source}: the root element is <{root_tag[0]}>; a URDF has <robot>")


def _build_model(xml_text: str, path: Path) -> pin.Model:
    with _captured_native_stderr() as captured:
        try:
            model = pin.buildModelFromXML(xml_text)
        except Exception as exc:  # Pinocchio raises ValueError or RuntimeError
            failure = exc
        else:
            failure = None
    messages = _urdfdom_messages(captured.text)
    if failure is not None:
        reason = "; ".join(messages) if messages else str(failure)
        raise URDFModelError(f"{path}: not a valid URDF model: {reason}") from failure
    if captured.text.strip():  # warnings from urdfdom on success: pass them on
        sys.stderr.write(captured.text)
    return model


def _urdfdom_messages(text: str) -> list[str]:
    """Extract urdfdom's ``Error:`` lines, without its source-location lines."""
    messages = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("Error:"):
            messages.append(line.removeprefix("Error:").strip())
    return messages


class _Captured:
    text = ""


@contextlib.contextmanager
def _captured_native_stderr():
    """Redirect file descriptor 2 (where urdfdom's C++ code prints) into a buffer.

    Process-wide while active: do not load models from several threads at once.
    """
    captured = _Captured()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.text = sink.read().decode("utf-8", errors="replace")


def _check_fixed_base(model: pin.Model, path: Path) -> None:
    for joint_id in range(1, model.njoints):
        kind = model.joints[joint_id].shortname()
        if kind in _UNACTUATED_BASE_JOINTS:
            raise UnsupportedModelError(
                f"{path}: joint {model.names[joint_id]!r} is a {kind.removeprefix('JointModel')} "
                "joint (a floating or planar base); nftsmc-pin supports fixed-base "
                "manipulators with revolute, continuous and prismatic joints"
            )


def lock_configuration(model: pin.Model, lock_joints) -> tuple[list[int], np.ndarray]:
    """The sorted joint ids to lock and the configuration to lock them at.

    ``lock_joints`` as in :func:`load_model`: names (locked at neutral) or ``{name: value}``.

    Raises:
        InvalidInputError: an unknown joint, or a value of the wrong size.
    """
    values = dict(lock_joints) if isinstance(lock_joints, Mapping) else dict.fromkeys(lock_joints)
    q_lock = pin.neutral(model)
    joint_ids = []
    for name, value in values.items():
        if not model.existJointName(name):
            available = ", ".join(model.names[1:])
            raise InvalidInputError(
                f"cannot lock joint {name!r}: no such joint (joints: {available})"
            )
        joint_id = model.getJointId(name)
        joint = model.joints[joint_id]
        if value is not None:
            q_lock[joint.idx_q : joint.idx_q + joint.nq] = as_vector(
                f"lock_joints[{name!r}]", np.atleast_1d(value), joint.nq
            )
        joint_ids.append(joint_id)
    return sorted(joint_ids), q_lock


def _lock(model: pin.Model, lock_joints) -> pin.Model:
    joint_ids, q_lock = lock_configuration(model, lock_joints)
    return pin.buildReducedModel(model, joint_ids, q_lock)
