"""Non-singular fast terminal sliding mode control with the smooth sign (the paper's law).

One file holds the law: its sliding surface (:func:`surface`, evaluated by the compiled
kernel, by the controller's diagnostics and by the robust design), its compiled law for one
joint (:func:`joint`), its class with its fixed default gains (the paper's, Section IV-B; a
law built with no gain at all takes gains designed for its robot, :mod:`.suited`), and its
kernel id.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba as nb
import numpy as np
import pinocchio as pin

from ..model.dynamics import mass_matrix
from . import base, layout
from .signs import check_order, order_value, smooth_sign
from .suited import DEFAULT

#: The law's id in the compiled kernels.
KERNEL = 0
# Its own rows of ``out``: the three accelerations whose torques are τ_eq, τ_sw, τ_c.
A_EQ, A_SW, A_C = layout.EXTRA, layout.EXTRA + 1, layout.EXTRA + 2


def surface(e, ed, k1, k2, gamma, beta, j):
    r"""The sliding variable's two parts (eq. 8), s = f(e) + g(ė).

    .. math::

        f(e) = e + k_1 |e|^{\gamma} \operatorname{sign}_j(e), \qquad
        g(\dot e) = k_2 |\dot e|^{\beta} \operatorname{sign}_j(\dot e)

    with ``j`` the sign's order as a float (0: the exact sign). Numbers or arrays (NumPy
    broadcasting, gains per joint).
    """
    return (e + k1 * np.abs(e) ** gamma * smooth_sign(e, j),
            k2 * np.abs(ed) ** beta * smooth_sign(ed, j))


_surface = nb.njit(inline="always", **layout.OPTIONS)(surface)


@nb.njit(inline="always", **layout.OPTIONS)
def joint(e, ed, a_ref, gains, i, out):
    """Joint i's commanded acceleration and s (and 0 guard hits); writes the law's rows.

    ``gains[:, i]`` = k1, k2, gamma, beta, rho + delta, K, j, phi (phi > 0: the switching
    term's sign_j(s) is sat(s/phi), a boundary layer; 0: none).
    """
    k1, k2, gamma, beta, j = gains[0, i], gains[1, i], gains[2, i], gains[3, i], gains[6, i]
    f, g = _surface(e, ed, k1, k2, gamma, beta, j)
    s = f + g
    abs_e, abs_ed = abs(e), abs(ed)
    a_eq = a_ref - (abs_ed ** (2.0 - beta) * (1.0 + k1 * gamma * abs_e ** (gamma - 1.0))
                    * smooth_sign(ed, j) / (k2 * beta))
    phi = gains[7, i]
    if phi > 0.0:  # the boundary layer: sat(s/phi) in place of sign_j(s)
        a_sw = -gains[4, i] * min(1.0, max(-1.0, s / phi))
    else:
        a_sw = -gains[4, i] * smooth_sign(s, j)
    a_c = -gains[5, i] * s
    out[A_EQ, i] = a_eq
    out[A_SW, i] = a_sw
    out[A_C, i] = a_c
    return a_eq + a_sw + a_c, s, 0


@dataclass(frozen=True)
class NFTSMCTerms:
    """The three parts of the last NFTSMC torque, τ = τ_eq + τ_sw + τ_c (eq. 9) [N m]."""

    tau_eq: np.ndarray  # equivalent control, eq. 13 (with the URDF's friction fed forward)
    tau_sw: np.ndarray  # switching (robustness) term, eq. 16
    tau_c: np.ndarray  # stabilisation term, eq. 17


@nb.njit(**layout.OPTIONS)
def _surface_rates(e, gains):
    """ė* of :meth:`NFTSMC.surface_rate` for each row of e (N, nv); ``gains`` as the kernel's."""
    n, nv = e.shape
    out = np.empty((n, nv))
    for b in range(n):
        for i in range(nv):
            k1, k2, gamma, beta, j = gains[0, i], gains[1, i], gains[2, i], gains[3, i], gains[6, i]
            x = e[b, i]
            f = x + k1 * abs(x) ** gamma * smooth_sign(x, j)
            target = abs(f) / k2
            rate = target ** (1.0 / beta)  # the exact sign's; with sign_j <= 1, g(rate) <= |f|
            if j != 0.0 and target > 0.0 and math.isfinite(target):
                low = high = rate
                for _ in range(2100):  # widen until g(high) >= |f|
                    if high ** beta * smooth_sign(high, j) >= target:
                        break
                    low, high = high, 2.0 * high
                for _ in range(60):
                    middle = 0.5 * (low + high)
                    if middle ** beta * smooth_sign(middle, j) < target:
                        low = middle
                    else:
                        high = middle
                rate = 0.5 * (low + high)
            out[b, i] = -rate if f > 0.0 else (rate if f < 0.0 else f)
    return out


class NFTSMC(base.Controller):
    r"""The paper's NFTSMC (eqs. 8, 13, 16, 17), per joint, on any model.

    Reference: L. Chaouech, M. Soltani, A. J. Telmoudi, A. Chaari, "Scalar Sign
    Function-Based NFTSMC for 2-DOF Robotic Arms".

    With e = q ⊖ q_ref, ė = v − v_ref and sign_j the smooth sign of eq. 7, each joint has
    the sliding variable of eq. 8

    .. math::

        s = e + k_1 |e|^{\gamma} \operatorname{sign}_j(e)
              + k_2 |\dot e|^{\beta} \operatorname{sign}_j(\dot e)

    and the commanded acceleration (eq. 13's bracket plus eqs. 16 and 17, which are all
    premultiplied by B⁻¹ = M)

    .. math::

        a_{cmd} = \ddot q_{ref}
          - \frac{1}{k_2 \beta} |\dot e|^{2-\beta}
            \left(1 + k_1 \gamma |e|^{\gamma-1}\right) \operatorname{sign}_j(\dot e)
          - (\rho + \delta) \operatorname{sign}_j(s) - K s,

    so τ = M a_cmd + C v + G, one RNEA call. With a boundary layer φ > 0 (not the paper's:
    the default gains' design sets it, docs/design.md), sign_j(s) in the switching term is
    sat(s/φ) = max(−1, min(1, s/φ)): the same term for |s| >= φ, linear inside.

    The law is the paper's as written, including where its derivation is not
    self-consistent:

    * eq. 10 differentiates the surface as if sign_j were the exact sign (for which
      d/dx(|x|^α sign x) = α|x|^(α−1)); sign_j's own derivative is ignored.
    * eq. 12 replaces ė by |ė| sign_j(ė), an identity only for the exact sign; with j = 2,
      sign_2(x) = 2x/(1+x²) equals sign(x) only at |x| = 1 and tends to 0 for large |x|,
      so for large |s| the switching term (ρ+δ) sign_j(s) fades instead of saturating.
    * eqs. 15-16 multiply the switching term by k_2 β |ė|^(β−1), which vanishes at ė = 0.

    Args:
        model: nominal model.
        k1, k2: surface gains, > 0 (scalar or length nv) [dimensionless, s^β].
        gamma, beta: exponents with 1 < beta < 2 and gamma > beta.
        rho, delta: switching gains, >= 0; only ρ + δ enters the law [rad/s^2].
        K: stabilisation gain, >= 0 [1/s^2 per unit of s].
        phi: the switching term's boundary layer, >= 0 [rad] (0: none, the paper's law);
            an optional gain: given the others, it is 0 unless given.
        j: order of sign_j, an even integer with 2 <= j <= 2**53 (Python or NumPy
            integer; bools and floats refused), or None for the exact sign.
        torque_limit: see :class:`~nftsmc_pin.controllers.base.Controller`.
    """

    KERNEL = KERNEL
    #: The gains of a law given some gains but not these (the paper's, Section IV-B).
    FIXED_GAINS: ClassVar[dict] = {"k1": 5.0, "k2": 0.8, "gamma": 1.5, "beta": 1.2, "rho": 0.7,
                                   "delta": 0.1, "K": 0.2, "j": 2, "phi": 0.0}
    #: Gains that may be left out of a full set (their fixed default, not a "partly given").
    OPTIONAL_GAINS = ("phi",)
    DESIGNED = True
    key = "nftsmc"
    name = "NFTSMC"
    sliding_unit = "rad"

    def __init__(self, model: pin.Model, k1=DEFAULT, k2=DEFAULT, gamma=DEFAULT, beta=DEFAULT,
                 rho=DEFAULT, delta=DEFAULT, K=DEFAULT, j=DEFAULT, phi=DEFAULT, *,
                 torque_limit=None, joint_dynamics=True):
        super().__init__(model, torque_limit=torque_limit, joint_dynamics=joint_dynamics)
        k1, k2, gamma, beta, rho, delta, K, j, phi = self._chosen(
            k1=k1, k2=k2, gamma=gamma, beta=beta, rho=rho, delta=delta, K=K, j=j, phi=phi)
        k1, k2 = self._gain("k1", k1), self._gain("k2", k2)
        gamma, beta = self._gain("gamma", gamma), self._gain("beta", beta)
        rho, delta, K = self._gain("rho", rho), self._gain("delta", delta), self._gain("K", K)
        self._require("k1", k1, k1 > 0, "k1 > 0")
        self._require("k2", k2, k2 > 0, "k2 > 0")
        self._require("beta", beta, (beta > 1) & (beta < 2), "1 < beta < 2")
        self._require("gamma", gamma, gamma > beta, "gamma > beta")
        self._require("rho", rho, rho >= 0, "rho >= 0")
        self._require("delta", delta, delta >= 0, "delta >= 0")
        self._require("K", K, K >= 0, "K >= 0")
        phi = self._gain("phi", phi)
        self._require("phi", phi, phi >= 0, "phi >= 0")
        with np.errstate(divide="ignore", over="ignore"):
            inverse = 1.0 / (k2 * beta)
        self._require("k2", k2, np.isfinite(inverse),
                      "1/(k2 beta) finite in float64 (k2 >= 1e-308 or so)")
        self.j = check_order(j, "NFTSMC")
        order = np.full(self.nv, order_value(self.j))
        self.gains = {"k1": k1, "k2": k2, "gamma": gamma, "beta": beta, "rho": rho,
                      "delta": delta, "K": K, "j": self.j}
        if np.any(phi > 0):  # a law without a layer keeps the paper's gain set
            self.gains["phi"] = phi
        self._gains = np.ascontiguousarray(
            np.vstack([k1, k2, gamma, beta, rho + delta, K, order, phi]))

    @staticmethod
    def sliding_surface(gains: dict, e, ed) -> tuple:
        """(f(e), g(ė)) of :func:`surface` for gains as the constructor takes them."""
        return surface(e, ed, gains["k1"], gains["k2"], gains["gamma"], gains["beta"],
                       order_value(gains.get("j")))

    def surface_rate(self, e: np.ndarray) -> np.ndarray:
        r"""ė*(e) with s(e, ė*) = 0, i.e. g(ė*) = −f(e) [rad/s].

        With the exact sign (``j=None``, the designed gains) in closed form,

        .. math:: \dot e^* = -\operatorname{sign}(f(e))\, (|f(e)| / k_2)^{1/\beta};

        with sign_j (j >= 2), g(x) = k₂ |x|^β sign_j(x) is odd and increasing for β > 1
        (sign_j(x) = sign_j(1/x) decays like j/|x|, slower than |x|^β grows), and ė* is found
        by bisection from that closed form, to 2⁻⁶⁰ of its bracket (compiled, per joint).
        """
        e = np.asarray(e, dtype=float)
        rows = np.ascontiguousarray(e.reshape(-1, self.nv))
        return _surface_rates(rows, self._gains).reshape(e.shape)

    def _terms(self, e, ed):
        g = self.gains
        f, h = self.sliding_surface(g, e, ed)
        s = f + h
        abs_e, abs_ed = np.abs(e), np.abs(ed)
        factor = 1.0 + g["k1"] * g["gamma"] * abs_e ** (g["gamma"] - 1.0)
        equivalent = abs_ed ** (2.0 - g["beta"]) * factor / (g["k2"] * g["beta"])
        return [("the surface term k1 |e|^gamma sign_j(e)", f - e, ("k1", "gamma")),
                ("the surface term k2 |ė|^beta sign_j(ė)", h, ("k2", "beta")),
                ("the sliding variable s", s, ("k1", "k2")),
                ("the factor 1 + k1 gamma |e|^(gamma-1)", factor, ("k1", "gamma")),
                ("the equivalent control |ė|^(2-beta) (1 + k1 gamma |e|^(gamma-1)) "
                 "/ (k2 beta)", equivalent, ("k1", "k2", "gamma", "beta")),
                ("the stabilisation term K s", g["K"] * s, ("K",))]

    def terms(self) -> NFTSMCTerms:
        """τ_eq, τ_sw and τ_c of the last :meth:`compute` call, before any saturation.

        Computed on demand (one CRBA and one RNEA call), so the hot path pays nothing:
        τ_sw = M a_sw, τ_c = M a_c and τ_eq = RNEA(q, v, a_eq) at the last state.
        """
        q, v = self._last_state()
        mass = mass_matrix(self.model, self.data, q)
        tau_eq = pin.rnea(self.model, self.data, q, v, self._out[A_EQ].copy())
        tau_eq = tau_eq + self.joint_dynamics_feed  # the URDF's friction, fed forward
        return NFTSMCTerms(tau_eq=tau_eq, tau_sw=mass @ self._out[A_SW],
                           tau_c=mass @ self._out[A_C])
