"""Terminal sliding mode control with a boundary layer (the paper's second baseline).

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
from .signs import smooth_sign
from .suited import DEFAULT

#: The law's id in the compiled kernels.
KERNEL = 2
#: Its own row of ``out``: 1.0 where the singularity guard acted at the last call.
GUARD = layout.EXTRA


def surface(e, ed, alpha, beta):
    """The sliding variable's two parts, s = f(e) + g(ė) = α |e|^β sign(e) + ė."""
    return alpha * np.abs(e) ** beta * smooth_sign(e, 0.0), ed


_surface = nb.njit(inline="always", **layout.OPTIONS)(surface)


@nb.njit(inline="always", **layout.OPTIONS)
def joint(e, ed, a_ref, gains, i, out):
    """Joint i's commanded acceleration, s and whether the guard acted (1 or 0).

    ``gains[:, i]`` = alpha, beta, K, phi, eps.
    """
    alpha, beta, eps = gains[0, i], gains[1, i], gains[4, i]
    f, g = _surface(e, ed, alpha, beta)
    s = f + g
    abs_e = abs(e)
    hit = 0
    if abs_e < eps:
        abs_e = eps
        hit = 1
        out[GUARD, i] = 1.0
    else:
        out[GUARD, i] = 0.0
    a_cmd = (a_ref - alpha * beta * abs_e ** (beta - 1.0) * ed
             - gains[2, i] * layout.saturation(s / gains[3, i]))
    return a_cmd, s, hit


class TSMC(base.BoundaryLayerController):
    r"""Textbook terminal sliding mode control, with an explicit guard at its singularity.

    The paper gives this baseline's gains (Section IV-B) but not its law; this is the
    standard form. Per joint, with e = q ⊖ q_ref, ė = v − v_ref and 0 < β < 1:

    .. math::

        s = \dot e + \alpha |e|^{\beta} \operatorname{sign}(e), \qquad
        a_{cmd} = \ddot q_{ref} - \alpha \beta |e|^{\beta - 1} \dot e
                  - K \operatorname{sat}(s / \phi),

    τ = M a_cmd + C v + G. The factor |e|^(β−1) is infinite at e = 0 (the singularity
    that NFTSMC's surface avoids). Guard: where |e| < ``eps``, the factor is evaluated at
    |e| = eps, which keeps torques finite; the surface itself is left unchanged. Each
    joint-step where the guard acted is counted in :attr:`guard_hits` (with
    :attr:`calls`, the number of compute calls, their ratio / nv is the share of steps),
    and :attr:`guard_active` tells which joints it acted on at the last call.

    Args:
        model: nominal model.
        alpha: surface gain α > 0.
        beta: surface power, 0 < β < 1.
        K: switching gain >= 0 [rad/s^2].
        phi: boundary-layer thickness φ > 0.
        eps: the guard's floor on |e| [rad or m], > 0.
        torque_limit: see :class:`~nftsmc_pin.controllers.base.Controller`.
    """

    KERNEL = KERNEL
    #: The gains of a law given some gains but not these (the paper's, Section IV-B).
    FIXED_GAINS: ClassVar[dict] = {"alpha": 1.45, "beta": 0.7, "K": 180.0, "phi": 0.004,
                                   "eps": 1e-6}
    DESIGNED = True
    key = "tsmc"
    name = "TSMC"
    sliding_unit = "rad/s"

    def __init__(self, model: pin.Model, alpha=DEFAULT, beta=DEFAULT, K=DEFAULT, phi=DEFAULT,
                 eps=DEFAULT, *, torque_limit=None,
                 joint_dynamics=True):
        super().__init__(model, torque_limit=torque_limit, joint_dynamics=joint_dynamics)
        alpha, beta, K, phi, eps = self._chosen(alpha=alpha, beta=beta, K=K, phi=phi, eps=eps)
        alpha, beta = self._gain("alpha", alpha), self._gain("beta", beta)
        K, phi, eps = self._gain("K", K), self._gain("phi", phi), self._gain("eps", eps)
        self._require("alpha", alpha, alpha > 0, "alpha > 0")
        self._require("beta", beta, (beta > 0) & (beta < 1), "0 < beta < 1")
        self._require("K", K, K >= 0, "K >= 0")
        self._require("phi", phi, phi > 0, "phi > 0")
        self._require("eps", eps, eps > 0, "eps > 0")
        with np.errstate(over="ignore", divide="ignore"):
            ceiling = alpha * beta * eps ** (beta - 1.0)  # the largest |e|^(beta-1) factor
        self._require("eps", eps, np.isfinite(ceiling),
                      "alpha beta eps^(beta-1) finite in float64 (eps too small for beta)")
        self.gains = {"alpha": alpha, "beta": beta, "K": K, "phi": phi, "eps": eps}
        self._gains = np.ascontiguousarray(np.vstack([alpha, beta, K, phi, eps]))

    @staticmethod
    def sliding_surface(gains: dict, e, ed) -> tuple:
        """(f(e), g(ė)) of :func:`surface` for gains as the constructor takes them."""
        return surface(e, ed, gains["alpha"], gains["beta"])

    def surface_rate(self, e: np.ndarray) -> np.ndarray:
        """ė*(e) = −α |e|^β sign(e) [rad/s] (s = ė + α |e|^β sign(e) = 0)."""
        e = np.asarray(e, dtype=float)
        return -self.gains["alpha"] * np.abs(e) ** self.gains["beta"] * np.sign(e)

    def _terms(self, e, ed):
        g = self.gains
        f, h = self.sliding_surface(g, e, ed)
        factor = g["alpha"] * g["beta"] * np.maximum(np.abs(e), g["eps"]) ** (g["beta"] - 1.0) * ed
        return [("the surface term alpha |e|^beta sign(e)", f, ("alpha", "beta")),
                ("the sliding variable s", f + h, ("alpha", "beta")),
                ("the term alpha beta |e|^(beta-1) ė", factor, ("alpha", "beta", "eps"))]

    @property
    def guard_active(self) -> np.ndarray:
        """Boolean mask of the joints where the singularity guard acted at the last call."""
        return self._out[GUARD] > 0.5
