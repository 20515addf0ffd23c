r"""An exciting trajectory for identification: a sum of sines per joint, inside the limits.

Robot identification records the robot along a periodic trajectory made of a few
harmonics of one fundamental (a finite Fourier series per joint): it moves every joint
at once over a band of speeds and accelerations, so that the regressor's columns are
far from one another, and its period is known, so that a log of whole periods averages
out well. Per joint i,

.. math::

    g_i(t) = \sum_{l=1}^{H} \frac{\alpha_{il} \sin(l \omega t) + \beta_{il} \cos(l \omega t)}{l},
    \qquad \omega = 2\pi / T,

with α, β drawn from a standard normal law by ``seed``; each g_i is normalised so that its
largest |g_i| over a period is 1, and

.. math::

    \delta_i(t) = \text{offset}_i + a_i \, g_i(t) / \max_t |g_i|,

so |δ_i − offset_i| ≤ a_i [rad], and |δ̇_i| ≤ a_i r_i with r_i = max|ġ_i| / max|g_i| [1/s].
:meth:`ExcitationReference.inside` chooses offset and a_i inside the URDF's position and
velocity limits (the rule of :func:`~nftsmc_pin.sim.reference.default_reference`, with
frequency r_i / 2π), so that a run along it is accepted by the run core, and optionally
under an acceleration limit.

**Fade-in.** A robot at rest cannot start on δ at t = 0 (δ̇(0) and δ̈(0) are not zero).
With ``fade`` = F > 0 the series is faded in over [0, F] by the quintic smoothstep
w(s) = 10 s³ − 15 s⁴ + 6 s⁵, s = t / F (w = 1 after F):

.. math::

    \delta_i(t) = \text{offset}_i + w(t)\, a_i\, g_i(t) / \max_t |g_i|,

so q, q̇, q̈ start at rest at the offset (w(0) = w′(0) = w″(0) = 0) and join the series at F
with no step (w′(F) = w″(F) = 0). |δ_i − offset_i| ≤ a_i still; the speed is at most
a_i (r_i + 1.875 / F) and the acceleration at most a_i (p_i + 3.75 r_i / F + 5.78 / F²)
(max w′ = 15/8, max w″ = 10/√3, in 1/F and 1/F²; p_i = max|g̈_i| / max|g_i|), which
:meth:`ExcitationReference.inside` uses. F = T (one period) is a good choice on a robot;
a log for identification may keep the fade (it is a motion like any).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..checks import integer, per_joint
from ..exceptions import InvalidInputError
from .reference import Reference, _check_options, _time, default_reference, smoothstep

#: Points per period per harmonic on which the peaks of g and ġ are found (the peak is
#: under-estimated by at most about (π / 256)² / 2 ≈ 1e-4 of itself).
_GRID = 256


@dataclass
class ExcitationReference(Reference):
    """A periodic sum of sines per joint, the trajectory a log to identify from follows.

    Attributes:
        amplitude: a_i, the largest |δ_i − offset_i| [rad] (scalar or per joint).
        period: T, the fundamental period [s]; a log of whole periods is best.
        harmonics: H, the number of harmonics l = 1..H (the highest frequency H / T [Hz]).
        seed: the seed of the coefficients α, β (another seed, another trajectory).
        offset: the centre of each joint's motion about ``base`` [rad].
        base: as :class:`~nftsmc_pin.sim.reference.Reference`'s (None: neutral).
        fade: F, the fade-in's length [s] (module text); 0: none, the series from t = 0.
    """

    amplitude: object = 0.3
    period: float = 10.0
    harmonics: int = 5
    seed: int = 0
    offset: object = 0.0
    base: object = None
    fade: float = 0.0

    def __post_init__(self):
        _check_options("ExcitationReference", self, ("amplitude", "offset"))
        _time("ExcitationReference", "period", self.period, positive=True)
        if not _time("ExcitationReference", "fade", self.fade) >= 0:
            raise InvalidInputError(f"ExcitationReference: fade must be >= 0 [s]; got "
                                    f"{self.fade!r}")
        integer("ExcitationReference", "harmonics", self.harmonics, 1, 1000)
        integer("ExcitationReference", "seed", self.seed, 0)

    def _series(self, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray]:
        """α, β (nv, H) normalised to max |g_i| = 1, the harmonics' ω l, r_i [1/s], p_i [1/s²]."""
        harmonics = int(self.harmonics)
        omega = 2 * math.pi / _time("ExcitationReference", "period", self.period, positive=True)
        rng = np.random.default_rng(int(self.seed))
        orders = np.arange(1, harmonics + 1)
        alpha = rng.standard_normal((nv, harmonics)) / orders
        beta = rng.standard_normal((nv, harmonics)) / orders
        rates = omega * orders
        phase = np.linspace(0.0, 2 * math.pi, _GRID * harmonics + 1)[:, None] * orders
        g = np.sin(phase) @ alpha.T + np.cos(phase) @ beta.T
        dg = (np.cos(phase) @ (alpha * rates).T - np.sin(phase) @ (beta * rates).T)
        ddg = -(np.sin(phase) @ (alpha * rates**2).T + np.cos(phase) @ (beta * rates**2).T)
        peak = np.abs(g).max(axis=0)
        return (alpha / peak[:, None], beta / peak[:, None], rates,
                np.abs(dg).max(axis=0) / peak, np.abs(ddg).max(axis=0) / peak)

    def peak_rate(self, nv: int) -> np.ndarray:
        """r_i = max|ġ_i| / max|g_i| [1/s]: the peak speed of joint i is a_i r_i."""
        return self._series(nv)[3]

    def peak_acceleration_rate(self, nv: int) -> np.ndarray:
        """p_i = max|g̈_i| / max|g_i| [1/s²]: the peak acceleration of joint i is a_i p_i."""
        return self._series(nv)[4]

    def displacement(self, t, nv):
        """See :meth:`Reference.displacement`."""
        alpha, beta, rates, *_ = self._series(nv)
        amplitude = per_joint("reference", "amplitude", self.amplitude, nv)
        offset = per_joint("reference", "offset", self.offset, nv)
        angle = np.multiply.outer(np.asarray(t, dtype=float), rates)  # (n, H)
        sine, cosine = np.sin(angle), np.cos(angle)
        a, b = alpha * amplitude[:, None], beta * amplitude[:, None]
        delta = offset + sine @ a.T + cosine @ b.T
        rate = cosine @ (a * rates).T - sine @ (b * rates).T
        accel = -(sine @ (a * rates**2).T + cosine @ (b * rates**2).T)
        fade = float(self.fade)
        if fade > 0:  # δ = offset + w x: (w x)' = w x' + w' x, (w x)'' = w x'' + 2 w' x' + w'' x
            w, dw, ddw = smoothstep(t, 0.0, fade)
            x = delta - offset
            accel = w * accel + 2 * dw * rate + ddw * x
            rate = w * rate + dw * x
            delta = offset + w * x
        return delta, rate, accel

    @classmethod
    def inside(cls, model: pin.Model, amplitude=0.5, period: float = 10.0, harmonics: int = 5,
               seed: int = 0, *, initial_error=0.0, margin: float = 0.05, fade: float = 0.0,
               acceleration=None) -> ExcitationReference:
        """An excitation fitted inside the URDF's position and velocity limits of ``model``.

        Per joint, the centre and a_i = min(amplitude, the room left in the position range,
        (1 − margin) v_max,i / r′_i) follow :func:`~nftsmc_pin.sim.reference.default_reference`
        (with frequency r′_i / 2π, r′_i = r_i + 1.875 / F with a fade-in F, else r_i): the
        band q_ref ± initial_error stays inside the range and the peak speed under
        (1 − margin) times the velocity limit. ``acceleration`` [rad/s²] (scalar or per
        joint; None: no limit, as the URDF has none) caps a_i further at
        (1 − margin) acceleration / p′_i, p′_i = p_i + 3.75 r_i / F + 5.78 / F² (module text).

        Raises:
            InvalidInputError: a bad option (named), or a robot with no room at all to move.
        """
        if not isinstance(model, pin.Model):
            raise InvalidInputError("ExcitationReference.inside: model must be a "
                                    f"pinocchio.Model; got {type(model).__name__}")
        unit = cls(amplitude=1.0, period=period, harmonics=harmonics, seed=seed, fade=fade)
        rate, fade = unit.peak_rate(model.nv), float(unit.fade)
        slope = 1.875 / fade if fade > 0 else 0.0  # max w' and max w'' [1/s, 1/s²]
        fitted = default_reference(model, amplitude=amplitude,
                                   frequency=(rate + slope) / (2 * math.pi),
                                   initial_error=initial_error, margin=margin,
                                   effort_share=None)  # a sinusoid's torque is not its own
        amp = np.abs(np.broadcast_to(fitted.amplitude, (model.nv,))).astype(float)
        if acceleration is not None:
            limit = per_joint("ExcitationReference.inside", "acceleration", acceleration,
                              model.nv)
            if not (np.all(np.isfinite(limit)) and np.all(limit > 0)):
                raise InvalidInputError("ExcitationReference.inside: acceleration must be > 0 "
                                        f"[rad/s^2]; got {acceleration!r}")
            curvature = 10 / math.sqrt(3) / fade**2 if fade > 0 else 0.0
            peak = unit.peak_acceleration_rate(model.nv) + 2 * slope * rate + curvature
            amp = np.minimum(amp, (1 - margin) * limit / peak)
        if not amp.any():
            raise InvalidInputError("ExcitationReference.inside: no joint has room to move "
                                    f"inside its limits with initial_error={initial_error!r}")
        return cls(amplitude=amp, period=period, harmonics=harmonics, seed=seed,
                   offset=np.broadcast_to(fitted.offset, (model.nv,)).astype(float), fade=fade)
