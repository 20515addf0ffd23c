"""What the controller does not know: external torques, joint friction, sensor noise.

External torques are functions of time, evaluated on a whole time grid at once
(:meth:`ExternalTorque.torque`); friction depends on the joint velocity and is applied
inside every integrator stage; measurement noise is drawn once per run from its seed, so
a run is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._validation import per_joint
from .exceptions import InvalidInputError


def _per_joint(name: str, value, nv: int) -> np.ndarray:
    return per_joint("disturbance", name, value, nv)


@dataclass
class ExternalTorque:
    """Base class of the external torques τ_ext(t) [N m] added to the plant's input.

    Subclasses implement :meth:`torque`; piecewise-constant ones also :meth:`torque_left`,
    the value just before t, which the integrator uses at the end of each step so that a
    jump on a step boundary does not act before it.
    """

    def torque(self, t: np.ndarray, nv: int) -> np.ndarray:
        """τ_ext on the grid ``t`` [s], shape (len(t), nv)."""
        raise NotImplementedError

    def torque_left(self, t: np.ndarray, nv: int) -> np.ndarray:
        """The left limit τ_ext(t⁻); equal to :meth:`torque` for continuous torques."""
        return self.torque(t, nv)


@dataclass
class ConstantTorque(ExternalTorque):
    """τ_ext(t) = value."""

    value: object = 0.0

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        return np.broadcast_to(_per_joint("value", self.value, nv), (len(t), nv)).copy()


@dataclass
class StepTorque(ExternalTorque):
    """τ_ext(t) = value for t >= t_step, 0 before."""

    value: object = 0.0
    t_step: float = 0.0

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        return (np.asarray(t)[:, None] >= self.t_step) * _per_joint("value", self.value, nv)

    def torque_left(self, t, nv):
        """See :meth:`ExternalTorque.torque_left`."""
        return (np.asarray(t)[:, None] > self.t_step) * _per_joint("value", self.value, nv)


@dataclass
class SinusoidTorque(ExternalTorque):
    """τ_ext(t) = amplitude sin(2π frequency t + phase); frequency in [Hz]."""

    amplitude: object = 0.0
    frequency: object = 1.0
    phase: object = 0.0

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        omega = 2 * math.pi * _per_joint("frequency", self.frequency, nv)
        angle = np.outer(t, omega) + _per_joint("phase", self.phase, nv)
        return _per_joint("amplitude", self.amplitude, nv) * np.sin(angle)


@dataclass
class RandomTorque(ExternalTorque):
    """Seeded Gaussian torque, held constant over intervals of ``hold`` seconds.

    Its value on [k hold, (k+1) hold) is std · N(0, 1) from ``numpy.random.default_rng(seed)``;
    the same seed gives the same torque on any grid.
    """

    std: object = 0.0
    hold: float = 0.01
    seed: int = 0

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        return self._held(np.floor(np.asarray(t) / self.hold), nv)

    def torque_left(self, t, nv):
        """See :meth:`ExternalTorque.torque_left`."""
        return self._held(np.maximum(np.ceil(np.asarray(t) / self.hold) - 1, 0), nv)

    def _held(self, index, nv):
        index = index.astype(np.int64)
        draws = np.random.default_rng(self.seed).standard_normal((int(index.max()) + 1, nv))
        return _per_joint("std", self.std, nv) * draws[index]


@dataclass
class SumTorque(ExternalTorque):
    """The sum of several external torques."""

    parts: list = field(default_factory=list)

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        total = np.zeros((len(t), nv))
        for part in self.parts:
            total += part.torque(t, nv)
        return total

    def torque_left(self, t, nv):
        """See :meth:`ExternalTorque.torque_left`."""
        total = np.zeros((len(t), nv))
        for part in self.parts:
            total += part.torque_left(t, nv)
        return total


@dataclass
class Friction:
    """Joint friction the controller does not model, τ_f = −b v − F_c tanh(v / v_s).

    ``viscous`` b [N m s/rad], ``coulomb`` F_c [N m]; the tanh with a small velocity scale
    ``smoothing`` v_s [rad/s] keeps the right-hand side smooth for RK4.
    """

    viscous: object = 0.0
    coulomb: object = 0.0
    smoothing: float = 1e-3


@dataclass
class MeasurementNoise:
    """Seeded Gaussian noise on the measured q (in the tangent space) and v.

    ``q_std`` [rad] and ``v_std`` [rad/s], scalars or per joint; the controller sees
    q ⊕ n_q and v + n_v. The two noises come from two independent streams spawned from
    ``numpy.random.SeedSequence(seed)``, so they can be drawn in time chunks with the same
    values as in one piece (:meth:`streams`).
    """

    q_std: object = 0.0
    v_std: object = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("q_std", "v_std"):
            value = np.asarray(getattr(self, name), dtype=float)
            if not (np.isfinite(value).all() and (value >= 0).all()):
                raise InvalidInputError(f"MeasurementNoise: {name} must be finite and >= 0; "
                                        f"got {getattr(self, name)!r}")

    def streams(self) -> tuple[np.random.Generator, np.random.Generator]:
        """The generators of n_q and n_v; successive draws continue each stream."""
        q_seed, v_seed = np.random.SeedSequence(self.seed).spawn(2)
        return np.random.default_rng(q_seed), np.random.default_rng(v_seed)

    def draw(self, n_steps: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """Noise samples (n_steps, nv) for q and for v."""
        q_stream, v_stream = self.streams()
        noise_q = q_stream.standard_normal((n_steps, nv)) * per_joint("noise", "q_std",
                                                                      self.q_std, nv)
        noise_v = v_stream.standard_normal((n_steps, nv)) * per_joint("noise", "v_std",
                                                                      self.v_std, nv)
        return noise_q, noise_v
