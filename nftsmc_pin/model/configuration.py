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
