"""Computed-torque (inverse dynamics) PD control, a familiar baseline for studies.

One file holds the law: its "surface" (:func:`surface`: s = ė, reported for comparison),
its compiled law for one joint (:func:`joint`), its class with its default gains, and its
kernel id.
"""

from __future__ import annotations

from typing import ClassVar

import numba as nb
import numpy as np
import pinocchio as pin

from . import base, layout
from .suited import DEFAULT

#: The law's id in the compiled kernels.
KERNEL = 3


def surface(e, ed):
    """The reported variable's two parts, s = f(e) + g(ė) = 0 + ė (numbers or arrays)."""
    return 0.0 * e, ed


@nb.njit(inline="always", **layout.OPTIONS)
def joint(e, ed, a_ref, gains, i, out):
    """Joint i's commanded acceleration and s (and 0 guard hits). ``gains[:, i]`` = kp, kd."""
    return a_ref - gains[0, i] * e - gains[1, i] * ed, ed, 0


class ComputedTorque(base.Controller):
    r"""Computed-torque control: feedback linearisation with a PD loop per joint.

    .. math::

        a_{cmd} = \ddot q_{ref} - k_p e - k_d \dot e, \qquad \tau = M a_{cmd} + C v + G,

    with e = q ⊖ q_ref and ė = v − v_ref. On the nominal plant each joint's error follows
    ë + k_d ė + k_p e = 0. Its :attr:`sliding_variable` reports ė.

    Args:
        model: nominal model.
        kp: stiffness gain >= 0 [1/s^2].
        kd: damping gain >= 0 [1/s].
        torque_limit: see :class:`~nftsmc_pin.controllers.base.Controller`.
    """

    KERNEL = KERNEL
    #: Its default gains, the same on every robot: the error dynamics ë + kd ė + kp e = 0
    #: (ωn = 10 rad/s, ζ = 1) do not depend on the robot's inertia.
    FIXED_GAINS: ClassVar[dict] = {"kp": 100.0, "kd": 20.0}
    key = "computed_torque"
    name = "ComputedTorque"
    sliding_unit = "rad/s"

    def __init__(self, model: pin.Model, kp=DEFAULT, kd=DEFAULT, *, torque_limit=None,
                 joint_dynamics=True):
        super().__init__(model, torque_limit=torque_limit, joint_dynamics=joint_dynamics)
        kp, kd = self._chosen(kp=kp, kd=kd)
        kp, kd = self._gain("kp", kp), self._gain("kd", kd)
        self._require("kp", kp, kp >= 0, "kp >= 0")
        self._require("kd", kd, kd >= 0, "kd >= 0")
        self.gains = {"kp": kp, "kd": kd}
        self._gains = np.ascontiguousarray(np.vstack([kp, kd]))

    @staticmethod
    def sliding_surface(gains: dict, e, ed) -> tuple:
        """(f(e), g(ė)) of :func:`surface` (the gains do not enter it)."""
        return surface(e, ed)

    def surface_rate(self, e: np.ndarray) -> np.ndarray:
        """ė*(e) = −(k_p / k_d) e [rad/s], the PD loop's first-order part (0 where k_d = 0).

        The URDF's joint dynamics are fed forward at v_ref + ė* (``joint_dynamics``).
        """
        kp, kd = self.gains["kp"], self.gains["kd"]
        ratio = np.divide(kp, kd, out=np.zeros_like(kp), where=kd > 0)
        return -ratio * e

    def _terms(self, e, ed):
        return [("the term kp e", self.gains["kp"] * e, ("kp",)),
                ("the term kd ė", self.gains["kd"] * ed, ("kd",))]
