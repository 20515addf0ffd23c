"""Loading fixed-base manipulator models from URDF files.

:func:`load_model` turns any URDF into a :class:`pinocchio.Model` and reports every
failure as an error of the library's hierarchy that names the file and the reason:
a missing file, malformed XML, a URDF that urdfdom rejects (its reason, which urdfdom
only prints on the process's standard error, is captured and put in the message), any
element urdfdom complains about while still building a model (a mass of ``nan``, an
unparsable inertia: urdfdom drops it and carries on with mass 0), a non-physical body or
an ill-posed joint (:mod:`nftsmc_pin.model.urdf_checks`), a mimic joint, a floating base, or a
model with nothing to actuate.

Loading is thread-safe: urdfdom's messages are captured by redirecting file descriptor 2,
which is process-wide, so the redirection is serialised by a lock and always undone.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import threading
from collections.abc import Iterable, Mapping
from pathlib import Path
from xml.parsers import expat

import numpy as np
import pinocchio as pin

from ..checks import ROBOT_FILE_LIMIT, _short, as_vector, flag, read_text
from ..exceptions import (
    InvalidInputError,
    UnsupportedModelError,
    URDFModelError,
    URDFNotFoundError,
    URDFParseError,
)
from . import urdf_checks

#: Pinocchio joint types that give a robot a free or planar base: not actuated joints.
_UNACTUATED_BASE_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar")

#: Serialises the redirection of file descriptor 2 (process-wide) across threads.
_STDERR_LOCK = threading.Lock()


def load_model(
    path: str | os.PathLike,
    *,
    lock_joints: Iterable[str] | Mapping[str, float | Iterable[float]] = (),
    gravity: Iterable[float] | None = None,
    floating_base: bool = False,
    allow_nonphysical_inertia: bool = False,
) -> pin.Model:
    """Build a fixed-base Pinocchio model from a URDF file.

    Args:
        path: the URDF file. Mesh paths inside it are not read here.
        lock_joints: joints to remove from the model by locking them (Pinocchio's
            reduced model), e.g. the Panda's fingers. A joint name (one string: one
            joint) or a sequence of names locks them at their neutral configuration; a
            mapping ``{name: value}`` locks each at the given position [rad or m], within
            its limits (a continuous joint takes an angle, or its (cos, sin) pair).
        gravity: the gravity vector in the world frame [m/s^2]; Pinocchio's default is
            (0, 0, -9.81).
        floating_base: accepted only as ``False``: the controllers need every degree of
            freedom actuated, so floating-base robots are refused with a clear error.
        allow_nonphysical_inertia: load a link whose inertia tensor is not positive
            semi-definite or breaks the triangle inequality with a
            :class:`~nftsmc_pin.exceptions.ModelWarning` instead of refusing it (published
            files have such links, e.g. PR2's and the Allegro hand's); the dynamics are then
            not a real body's. A negative or non-finite mass is refused regardless.

    Returns:
        The model, with ``nv >= 1`` actuated degrees of freedom.

    Raises:
        URDFNotFoundError: ``path`` does not exist, is not a regular file (a folder, a
            FIFO, a device), is a loop of symbolic links, is larger than
            :data:`~nftsmc_pin.checks.ROBOT_FILE_LIMIT`, or is URDF text, not a path.
        URDFParseError: the file is not well-formed XML, or declares a DTD or entities
            (refused so that an untrusted URDF cannot pull in other files).
        URDFModelError: urdfdom/Pinocchio rejects the robot description, or urdfdom
            complains about an element it then drops (its reason is in the message); a
            link whose mass or inertia no rigid body has (negative or non-finite mass, an
            inertia tensor that is not positive semi-definite or breaks the triangle
            inequality); a joint with a zero axis, an inverted position range, or negative
            effort, velocity, damping or friction; a joint that moves no mass (a singular
            mass matrix at the neutral configuration); a mimic joint left unlocked.
        UnsupportedModelError: a floating or planar base, or no actuated joint left.
        InvalidInputError: ``floating_base`` or ``allow_nonphysical_inertia`` not True or
            False (``'no'`` would read as on), a ``path`` that is not a str or os.PathLike, a bad
            ``lock_joints`` (type, unknown or fixed joint, the universe, a value outside
            the limits), or a bad gravity vector.
    """
    if flag("load_model", "floating_base", floating_base):
        raise UnsupportedModelError(
            "floating-base models are not supported: nftsmc-pin controls fixed-base "
            "manipulators whose every joint is actuated; load the URDF with its base "
            "fixed to the world (floating_base=False)"
        )
    path = _as_path(path)
    locks = lock_spec(lock_joints)
    model, description = load_unlocked(path, allow_nonphysical_inertia)
    if locks:
        model = _lock(model, locks, description)
    urdf_checks.check_mimic(description, model, path)
    if model.nv == 0:
        raise UnsupportedModelError(
            f"{path}: the model has no actuated joint (nv = 0) once fixed and locked "
            "joints are removed; nftsmc-pin needs at least one revolute, continuous or "
            "prismatic joint"
        )
    urdf_checks.check_mass_matrix(model, path)
    urdf_checks.check_friction_within_effort(model, path)
    if gravity is not None:
        model.gravity.linear = as_vector("gravity", gravity, 3)
    return model


def load_unlocked(path: str | os.PathLike, allow_nonphysical_inertia: bool = False,
                  ) -> tuple[pin.Model, urdf_checks.Description]:
    """The URDF's full model and description, checked as far as locking allows.

    No joint is locked and mimic joints are independent ones; every check of
    :func:`load_model` that does not depend on locking is made. For geometry (the
    viewer), which is built on the full model before locking.

    Raises:
        As :func:`load_model`, except for the checks made after locking (mimic joints, no
        actuated joint, a singular mass matrix).
    """
    model, description, _ = read_unlocked(path, allow_nonphysical_inertia)
    return model, description


def read_unlocked(path: str | os.PathLike, allow_nonphysical_inertia: bool = False,
                  ) -> tuple[pin.Model, urdf_checks.Description, str]:
    """:func:`load_unlocked`, and the URDF text it read and checked.

    For the viewer's geometry, so that the model and the meshes come from one reading of
    the file.
    """
    allow_nonphysical_inertia = flag("load_model", "allow_nonphysical_inertia",
                                     allow_nonphysical_inertia)
    path = _as_path(path)
    xml_text = _read_urdf_text(path)
    description = urdf_checks.read_description(xml_text)

    def explain():  # Pinocchio failed without urdfdom's reason: ours may name the culprit
        urdf_checks.check_description(description, path,
                                      allow_nonphysical_inertia=allow_nonphysical_inertia)

    model = _build_model(xml_text, path, explain)
    urdf_checks.check_description(description, path,
                                  allow_nonphysical_inertia=allow_nonphysical_inertia)
    _check_fixed_base(model, path)
    return model, description, xml_text


def _as_path(path) -> Path:
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, str | os.PathLike):
        raise InvalidInputError(f"the URDF path must be a str or os.PathLike; got "
                                f"{_short(path)} ({type(path).__name__})")
    _refuse_text_as_path(os.fspath(path))
    return Path(path)


def _read_urdf_text(path: Path) -> str:
    """The URDF's text: a regular file of at most :data:`~nftsmc_pin.checks.ROBOT_FILE_LIMIT`."""
    text = read_text(path, "URDF", limit=ROBOT_FILE_LIMIT, error=URDFNotFoundError,
                     decode_error=URDFParseError)
    check_xml(text, path)
    return text


def _refuse_text_as_path(path: str) -> None:
    """Refuse URDF text given where a path is expected, with the first characters only."""
    head = path.lstrip()
    if head.startswith("<") and (">" in head) and not os.path.lexists(path):
        raise URDFNotFoundError(
            f"the URDF path {' '.join(head[:40].split())!r}... looks like URDF text, not a "
            "path: load_model reads a file; write the text to a .urdf file and pass its path")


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


def _build_model(xml_text: str, path: Path, explain=None) -> pin.Model:
    with _captured_native_stderr() as captured:
        try:
            model = pin.buildModelFromXML(xml_text)
        except Exception as exc:  # Pinocchio raises ValueError or RuntimeError
            failure = exc
        else:
            failure = None
    messages = _urdfdom_messages(captured.text)
    other = _other_output(captured.text)
    if other:  # urdfdom's warnings, or what other threads wrote meanwhile: pass them on
        with contextlib.suppress(Exception):
            sys.stderr.write(other)
            sys.stderr.flush()
    if failure is not None:
        if not messages and explain is not None:
            explain()  # e.g. Pinocchio's "min_effort > max_effort" names no joint
        reason = "; ".join(messages) if messages else str(failure)
        raise URDFModelError(f"{path}: not a valid URDF model: {reason}") from failure
    if messages:  # urdfdom dropped an element it could not read (a mass of nan: mass 0)
        raise URDFModelError(f"{path}: urdfdom rejected part of the robot description (it "
                             f"would load without it): {'; '.join(messages)}")
    return model


def _other_output(text: str) -> str:
    """The captured text without urdfdom's ``Error:`` lines and their location lines."""
    kept, after_error = [], False
    for line in text.splitlines(keepends=True):
        stripped = line.strip()
        if stripped.startswith("Error:"):
            after_error = True
            continue
        if after_error and stripped.startswith("at line "):
            continue
        after_error = False
        kept.append(line)
    return "".join(kept)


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

    The redirection is process-wide, so it is held under :data:`_STDERR_LOCK`: two
    threads interleaving their save and restore would otherwise leave fd 2 pointing at
    one's deleted temporary file. Output other threads write to fd 2 meanwhile lands in
    the buffer too, and is passed on afterwards.
    """
    captured = _Captured()
    with _STDERR_LOCK:
        with contextlib.suppress(Exception):  # a replaced sys.stderr may not flush
            sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # no fd 2 (a daemon closed it): capture anyway, then close it again
            saved = None
        try:
            with tempfile.TemporaryFile(mode="w+b") as sink:  # may itself get fd 2 if free
                if sink.fileno() != 2:
                    os.dup2(sink.fileno(), 2)
                try:
                    yield captured
                finally:
                    if saved is not None:
                        os.dup2(saved, 2)
                    elif sink.fileno() != 2:
                        os.close(2)
                    sink.seek(0)
                    captured.text = sink.read().decode("utf-8", errors="replace")
        finally:
            if saved is not None:
                os.close(saved)


def _check_fixed_base(model: pin.Model, path: Path) -> None:
    for joint_id in range(1, model.njoints):
        kind = model.joints[joint_id].shortname()
        if kind in _UNACTUATED_BASE_JOINTS:
            raise UnsupportedModelError(
                f"{path}: joint {model.names[joint_id]!r} is a {kind.removeprefix('JointModel')} "
                "joint (a floating or planar base); nftsmc-pin supports fixed-base "
                "manipulators with revolute, continuous and prismatic joints"
            )


def lock_spec(lock_joints) -> dict:
    """``lock_joints`` as a dict ``{name: value or None}``; see :func:`load_model`.

    Raises:
        InvalidInputError: not a name, a sequence of names or a mapping with name keys.
    """
    expected = ("lock_joints must be a joint name, a sequence of joint names or a mapping "
                "{name: position}")
    if lock_joints is None:
        return {}
    if isinstance(lock_joints, str):
        return {lock_joints: None}
    if isinstance(lock_joints, Mapping):
        names, values = list(lock_joints.keys()), list(lock_joints.values())
    elif isinstance(lock_joints, bytes | bytearray) or not isinstance(lock_joints, Iterable):
        raise InvalidInputError(f"{expected}; got {lock_joints!r} "
                                f"({type(lock_joints).__name__})")
    else:
        names = list(lock_joints)
        values = [None] * len(names)
    for name in names:
        if not isinstance(name, str):
            raise InvalidInputError(f"{expected}; got the element {name!r} "
                                    f"({type(name).__name__}), not a joint name")
    return dict(zip(names, values, strict=True))


def lock_configuration(model: pin.Model, lock_joints,
                       description: urdf_checks.Description | None = None,
                       ) -> tuple[list[int], np.ndarray]:
    """The sorted joint ids to lock and the configuration to lock them at.

    ``lock_joints`` as in :func:`load_model`: names (locked at neutral) or ``{name: value}``.

    Raises:
        InvalidInputError: a bad type, the universe, an unknown or fixed joint, or a value
            of the wrong size or outside the joint's limits.
    """
    values = lock_spec(lock_joints)
    q_lock = pin.neutral(model)
    joint_ids = []
    for name, value in values.items():
        if name == "universe":
            raise InvalidInputError("cannot lock joint 'universe': it is the world itself, "
                                    "not a joint of the robot")
        if not model.existJointName(name):
            available = ", ".join(model.names[1:])
            spec = None if description is None else description.joints.get(name)
            if spec is not None and spec.kind == "fixed":
                raise InvalidInputError(f"cannot lock joint {name!r}: it is a fixed joint "
                                        f"already (movable joints: {available})")
            raise InvalidInputError(
                f"cannot lock joint {name!r}: no such joint (joints: {available})"
            )
        joint_id = model.getJointId(name)
        joint = model.joints[joint_id]
        if value is not None:
            q_lock[joint.idx_q : joint.idx_q + joint.nq] = _lock_value(model, joint, name,
                                                                       value)
        joint_ids.append(joint_id)
    return sorted(joint_ids), q_lock


def _lock_value(model: pin.Model, joint, name: str, value) -> np.ndarray:
    """The configuration of one locked joint: its position(s), checked against its limits."""
    label = f"lock_joints[{name!r}]"
    if isinstance(value, bool | str | bytes):
        raise InvalidInputError(f"{label} must be a position [rad or m]; got {value!r}")
    try:
        array = np.atleast_1d(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{label} must be a position [rad or m]; got {value!r}") from exc
    if joint.nq == 2 and joint.nv == 1 and array.size == 1:  # continuous: an angle
        angle = as_vector(label, array, 1)[0]
        return np.array([math.cos(angle), math.sin(angle)])
    q = as_vector(label, array, joint.nq)
    if joint.nq == 2 and joint.nv == 1:
        if abs(math.hypot(*q) - 1.0) > 1e-9:
            raise InvalidInputError(f"{label} must be an angle [rad] or a unit (cos, sin) "
                                    f"pair for a continuous joint; got {q.tolist()} (norm "
                                    f"{math.hypot(*q):.6g})")
        return q
    lower = model.lowerPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
    upper = model.upperPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
    if ((q < lower) | (q > upper)).any():
        raise InvalidInputError(f"{label} = {q.tolist()} is outside the joint's position "
                                f"range [{lower.tolist()}, {upper.tolist()}]")
    return q


def _lock(model: pin.Model, lock_joints, description=None) -> pin.Model:
    joint_ids, q_lock = lock_configuration(model, lock_joints, description)
    return pin.buildReducedModel(model, joint_ids, q_lock)
