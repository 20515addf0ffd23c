"""Computed-torque (inverse dynamics) PD control, a familiar baseline for studies."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import base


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

    name = "ComputedTorque"

    def __init__(self, model: pin.Model, kp=100.0, kd=20.0, *, torque_limit=None):
        super().__init__(model, torque_limit=torque_limit)
        self._LAW = base._kernels().COMPUTED_TORQUE
        kp, kd = self._gain("kp", kp), self._gain("kd", kd)
        self._require("kp", kp, kp >= 0, "kp >= 0")
        self._require("kd", kd, kd >= 0, "kd >= 0")
        self.gains = {"kp": kp, "kd": kd}
        self._gains = np.ascontiguousarray(np.vstack([kp, kd]))

    def _terms(self, e, ed):
        return [("the term kp e", self.gains["kp"] * e, ("kp",)),
                ("the term kd ė", self.gains["kd"] * ed, ("kd",))]
