r"""Configurations of joints whose coordinates are a unit vector (continuous joints, ...).

A continuous joint has nq = 2 coordinates (cos θ, sin θ) for nv = 1 velocity; a spherical
joint a unit quaternion; a planar joint (x, y, cos θ, sin θ). Pinocchio uses these
coordinates as they are: with (cos θ, sin θ) scaled by r, RNEA's joint "rotation" is
scaled by r too, and the torque with it (by r² for the inertial terms). So every
configuration the library takes (a controller's ``q`` and ``q_ref``, ``simulate``'s
``q0``, a reference's ``base``) goes through :func:`unit_configuration`:

* each unit block u with | ‖u‖ − 1 | <= :data:`UNIT_TOLERANCE` is normalised, u / ‖u‖
  (``q`` is left as it is when ``pin.isNormalized`` finds every block within 8 ulp of
  norm 1, as ``pin.integrate`` leaves them);
* beyond that tolerance (a zero vector, an angle passed where (cos, sin) is expected, a
  drifted state) it is refused with :class:`~nftsmc_pin.exceptions.InvalidInputError`
  naming the joint, its coordinates and their norm.

The tolerance, 1e-6, takes (cos, sin) computed in float32 (errors about 6e-8) and refuses
anything a rounding error cannot explain.

:class:`AngleChart` gives models of vector-space and continuous joints nv coordinates x,
q = q_n ⊕ x (x = θ on a continuous joint): what samples a box of joint positions (the robust
design's region) samples x and maps it to (cos θ, sin θ).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidInputError

#: The largest | ‖u‖ − 1 | normalised silently; beyond it the configuration is refused.
UNIT_TOLERANCE = 1e-6
_ROUNDING = 8 * np.finfo(np.float64).eps  # already unit, to rounding

# (offset of the unit block in the joint's coordinates, its size, what it is)
_BLOCKS = {
    "JointModelRUBX": (0, 2, "continuous, (cos, sin)"),
    "JointModelRUBY": (0, 2, "continuous, (cos, sin)"),
    "JointModelRUBZ": (0, 2, "continuous, (cos, sin)"),
    "JointModelRevoluteUnboundedUnaligned": (0, 2, "continuous, (cos, sin)"),
    "JointModelSpherical": (0, 4, "spherical, a unit quaternion"),
    "JointModelPlanar": (2, 2, "planar, (x, y, cos, sin)"),
    "JointModelFreeFlyer": (3, 4, "free-flyer, (x, y, z, unit quaternion)"),
}


class UnitBlocks:
    """The unit-norm coordinate blocks of a model, found once (per controller or run).

    Attributes:
        blocks: (joint name, first coordinate, size, description) per block.
        other: names of joints with nq != nv of a kind not listed here; their
            coordinates are normalised by ``pin.normalize`` without a tolerance check.
    """

    def __init__(self, model: pin.Model):
        self.model = model
        self.blocks, self.other = [], []
        for joint_id in range(1, model.njoints):
            joint = model.joints[joint_id]
            if joint.nq == joint.nv:
                continue
            spec = _BLOCKS.get(joint.shortname())
            if spec is None:
                self.other.append(model.names[joint_id])
                continue
            offset, size, what = spec
            self.blocks.append((model.names[joint_id], joint.idx_q + offset, size, what))
        self._index = [np.arange(start, start + size) for _, start, size, _ in self.blocks]

    def __bool__(self) -> bool:
        return bool(self.blocks or self.other)

    def squared_norms(self, q: np.ndarray) -> np.ndarray:
        """‖u‖² of every block of ``q``."""
        return np.array([q[i] @ q[i] for i in self._index])

    def check(self, owner: str, name: str, q: np.ndarray) -> np.ndarray:
        """``q`` with each unit block normalised, or ``q`` itself when all are unit already.

        Raises:
            InvalidInputError: a block whose norm is more than ``UNIT_TOLERANCE`` from 1.
        """
        # One Pinocchio call in the usual case (unit pairs); the rest only off the circle.
        if pin.isNormalized(self.model, q, _ROUNDING):
            return q
        if self.blocks:
            q = self._normalised(owner, name, q)
        if self.other:
            q = pin.normalize(self.model, q)
        return q

    def _normalised(self, owner: str, name: str, q: np.ndarray) -> np.ndarray:
        norms = np.sqrt(self.squared_norms(q))
        bad = ~(np.abs(norms - 1.0) <= UNIT_TOLERANCE)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            joint, start, size, what = self.blocks[i]
            where = f"{owner}: " if owner else ""
            raise InvalidInputError(
                f"{where}{name} is not a valid configuration: joint {joint!r} ({what}) has "
                f"coordinates {name}[{start}:{start + size}] = {q[start:start + size].tolist()} "
                f"of norm {norms[i]:.9g}, which must be 1 (to within {UNIT_TOLERANCE:g}); give "
                "unit vectors, e.g. pin.normalize(model, q), or angles through "
                "pin.integrate(model, pin.neutral(model), angles)")
        q = q.copy()
        for index, norm in zip(self._index, norms, strict=True):
            q[index] /= norm
        return q


def unit_configuration(model: pin.Model, owner: str, name: str, q: np.ndarray) -> np.ndarray:
    """:meth:`UnitBlocks.check` for a one-off configuration (finds the blocks each call)."""
    blocks = UnitBlocks(model)
    return blocks.check(owner, name, q) if blocks else q


class AngleChart:
    r"""Joint coordinates x (size nv) for models whose joints are 1-dof or vector-space.

    x is the displacement from the neutral configuration, q = q_n ⊕ x =
    ``pin.integrate(model, pin.neutral(model), x)``: on a revolute, prismatic or other
    vector-space joint x = q (their neutral is zero), on a continuous joint x = θ, the
    angle of its (cos θ, sin θ) pair [rad]. What is sampled in a box of joint positions (the
    robust design's region) is sampled in x and mapped to q (:meth:`configurations`);
    configurations along a trajectory map back with their angles unwrapped in time
    (:meth:`angles`), so a reference crossing θ = ±π stays one interval of x.

    Attributes:
        continuous: (nv,) True at the velocity index of each continuous joint.

    Raises:
        InvalidInputError: a joint that is neither (spherical, planar, free-flyer), named.
    """

    def __init__(self, model: pin.Model, owner: str = ""):
        self.model, self.nq, self.nv = model, model.nq, model.nv
        self.continuous = np.zeros(model.nv, dtype=bool)
        plain_q, plain_v, cos_q, angle_v = [], [], [], []
        for joint_id in range(1, model.njoints):
            joint = model.joints[joint_id]
            if joint.nq == joint.nv:
                plain_q += range(joint.idx_q, joint.idx_q + joint.nq)
                plain_v += range(joint.idx_v, joint.idx_v + joint.nv)
            elif _BLOCKS.get(joint.shortname(), (None, None, ""))[2].startswith("continuous"):
                cos_q.append(joint.idx_q)
                angle_v.append(joint.idx_v)
            else:
                where = f"{owner}: " if owner else ""
                raise InvalidInputError(
                    f"{where}joint {model.names[joint_id]!r} ({joint.shortname()}, nq = "
                    f"{joint.nq}, nv = {joint.nv}) is neither a vector-space nor a continuous "
                    "joint; only those are supported here")
        self.continuous[angle_v] = True
        self._plain_q, self._plain_v = np.array(plain_q, int), np.array(plain_v, int)
        self._cos_q, self._angle_v = np.array(cos_q, int), np.array(angle_v, int)
        self._neutral = pin.neutral(model)[self._plain_q]

    @property
    def identity(self) -> bool:
        """True on vector-space models: x = q, both maps return their argument."""
        return self.nq == self.nv

    def configurations(self, x: np.ndarray) -> np.ndarray:
        """The configurations q (S, nq) of coordinates x (S, nv): q_n + x, (cos x, sin x)."""
        if self.identity:
            return x
        x = np.asarray(x, dtype=float)
        q = np.empty((*x.shape[:-1], self.nq))
        q[..., self._plain_q] = self._neutral + x[..., self._plain_v]
        angle = x[..., self._angle_v]
        q[..., self._cos_q], q[..., self._cos_q + 1] = np.cos(angle), np.sin(angle)
        return q

    def angles(self, q: np.ndarray) -> np.ndarray:
        """The coordinates x (T, nv) of configurations q (T, nq) along a path, angles unwrapped.

        θ = atan2(sin, cos) in (−π, π] at the first row, then continued without jumps
        (``np.unwrap`` along the rows): consecutive rows must be less than π apart.
        """
        if self.identity:
            return q
        q = np.asarray(q, dtype=float)
        x = np.empty((*q.shape[:-1], self.nv))
        x[..., self._plain_v] = q[..., self._plain_q] - self._neutral
        angle = np.arctan2(q[..., self._cos_q + 1], q[..., self._cos_q])
        x[..., self._angle_v] = np.unwrap(angle, axis=0) if angle.ndim > 1 else angle
        return x
