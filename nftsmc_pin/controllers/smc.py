"""Conventional sliding mode control with a boundary layer (the paper's first baseline).

One file holds the law: its sliding surface (:func:`surface`), its compiled law for one
joint (:func:`joint`), its class with its fixed default gains (the paper's, Section IV-B; a
law built with no gain at all takes gains designed for its robot, :mod:`.suited`), and its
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
KERNEL = 1


def surface(e, ed, lam):
    """The sliding variable's two parts, s = f(e) + g(ė) = λ e + ė (numbers or arrays)."""
    return lam * e, ed


_surface = nb.njit(inline="always", **layout.OPTIONS)(surface)


@nb.njit(inline="always", **layout.OPTIONS)
def joint(e, ed, a_ref, gains, i, out):
    """Joint i's commanded acceleration and s (and 0 guard hits). ``gains[:, i]`` = lam, K, phi."""
    lam = gains[0, i]
    f, g = _surface(e, ed, lam)
    s = f + g
    return a_ref - lam * ed - gains[1, i] * layout.saturation(s / gains[2, i]), s, 0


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

    KERNEL = KERNEL
    #: The gains of a law given some gains but not these (the paper's, Section IV-B).
    FIXED_GAINS: ClassVar[dict] = {"lam": 1.0, "K": 10.0, "phi": 0.006}
    DESIGNED = True
    key = "smc"
    name = "SMC"
    sliding_unit = "rad/s"

    def __init__(self, model: pin.Model, lam=DEFAULT, K=DEFAULT, phi=DEFAULT, *,
                 torque_limit=None, joint_dynamics=True):
        super().__init__(model, torque_limit=torque_limit, joint_dynamics=joint_dynamics)
        lam, K, phi = self._chosen(lam=lam, K=K, phi=phi)
        lam, K, phi = self._gain("lam", lam), self._gain("K", K), self._gain("phi", phi)
        self._require("lam", lam, lam > 0, "lam > 0")
        self._require("K", K, K >= 0, "K >= 0")
        self._require("phi", phi, phi > 0, "phi > 0")
        self.gains = {"lam": lam, "K": K, "phi": phi}
        self._gains = np.ascontiguousarray(np.vstack([lam, K, phi]))

    @staticmethod
    def sliding_surface(gains: dict, e, ed) -> tuple:
        """(f(e), g(ė)) of :func:`surface` for gains as the constructor takes them."""
        return surface(e, ed, gains["lam"])

    def surface_rate(self, e: np.ndarray) -> np.ndarray:
        """ė*(e) = −λ e [rad/s] (s = ė + λ e = 0)."""
        return -self.gains["lam"] * np.asarray(e, dtype=float)

    def _terms(self, e, ed):
        f, g = self.sliding_surface(self.gains, e, ed)
        return [("the surface term lam e", f, ("lam",)),
                ("the sliding variable s = ė + lam e", f + g, ("lam",)),
                ("the term lam ė", self.gains["lam"] * ed, ("lam",))]
