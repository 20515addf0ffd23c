"""Conventional sliding mode control with a boundary layer (the paper's first baseline)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import base


class SMC(base.BoundaryLayerController):
    r"""Textbook computed-torque sliding mode control with a saturated switching term.

    The paper gives this baseline's gains (Section IV-B) but not its law; this is the
    standard form. Per joint, with e = q ⊖ q_ref and ė = v − v_ref:

    .. math::

        s = \dot e + \lambda e, \qquad
        a_{cmd} = \ddot q_{ref} - \lambda \dot e - K \operatorname{sat}(s / \phi),

    τ = M a_cmd + C v + G, where sat clips to [-1, 1]; the boundary layer φ replaces the
    discontinuous sign(s) to limit chattering.

    Args:
        model: nominal model.
        lam: surface slope λ > 0 [1/s].
        K: switching gain >= 0 [rad/s^2].
        phi: boundary-layer thickness φ > 0 [rad/s].
        torque_limit: see :class:`~nftsmc_pin.controllers.base.Controller`.
    """

    name = "SMC"

    def __init__(self, model: pin.Model, lam=1.0, K=10.0, phi=0.006, *, torque_limit=None):
        super().__init__(model, torque_limit=torque_limit)
        self._LAW = base._kernels().SMC
        lam, K, phi = self._gain("lam", lam), self._gain("K", K), self._gain("phi", phi)
        self._require("lam", lam, lam > 0, "lam > 0")
        self._require("K", K, K >= 0, "K >= 0")
        self._require("phi", phi, phi > 0, "phi > 0")
        self.gains = {"lam": lam, "K": K, "phi": phi}
        self._gains = np.ascontiguousarray(np.vstack([lam, K, phi]))

    def _terms(self, e, ed):
        lam = self.gains["lam"]
        return [("the surface term lam e", lam * e, ("lam",)),
                ("the sliding variable s = ė + lam e", ed + lam * e, ("lam",)),
                ("the term lam ė", lam * ed, ("lam",))]
