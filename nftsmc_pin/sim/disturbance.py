"""What the controller does not know: external torques, joint friction, sensor noise.

External torques are functions of time, evaluated on a whole time grid at once
(:meth:`ExternalTorque.torque`); friction depends on the joint velocity and is applied
inside every integrator stage; measurement noise is drawn once per run from its seed, so
a run is reproducible.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from ..checks import _got, integer, per_joint, real_number, real_option
from ..exceptions import InvalidInputError


def _per_joint(name: str, value, nv: int) -> np.ndarray:
    return per_joint("disturbance", name, value, nv)


def _option(owner: str, name: str, value, minimum: float | None = None) -> None:
    """Check a scalar-or-per-joint parameter: finite real numbers (>= minimum if given)."""
    array = real_option(owner, name, value)
    if minimum is not None and not (array >= minimum).all():
        raise InvalidInputError(f"{owner}: {name} must be >= {minimum:g}; got {array.tolist()}")


def _finite(owner: str, name: str, value, constraint: str = "finite", unit: str = "s",
            positive: bool = False) -> float:
    """A finite real number (> 0 if ``positive``), as a float."""
    number = real_number(owner, name, value, constraint, unit)
    if not math.isfinite(number) or (positive and not number > 0):
        raise InvalidInputError(f"{owner}: {name} must be a real number with {constraint} "
                                f"[{unit}]; got {value!r}")
    return number


def _seed(owner: str, value) -> int:
    """A seed for ``numpy.random``: an integer >= 0 (None refused: a run must be reproducible)."""
    if value is None:
        raise InvalidInputError(f"{owner}: seed must be an integer >= 0 (None would give an "
                                "unreproducible run); got None")
    return integer(owner, "seed", value, 0)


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

    def __post_init__(self):
        _option("ConstantTorque", "value", self.value)

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        return np.broadcast_to(_per_joint("value", self.value, nv), (len(t), nv)).copy()


@dataclass
class StepTorque(ExternalTorque):
    """τ_ext(t) = value for t >= t_step, 0 before.

    ``value`` [N m], finite, scalar or per joint; ``t_step`` a finite time [s] (NaN, which
    no time would ever reach, is refused).
    """

    value: object = 0.0
    t_step: float = 0.0

    def __post_init__(self):
        _option("StepTorque", "value", self.value)
        _finite("StepTorque", "t_step", self.t_step)

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        t_step = _finite("StepTorque", "t_step", self.t_step)
        return (np.asarray(t)[:, None] >= t_step) * _per_joint("value", self.value, nv)

    def torque_left(self, t, nv):
        """See :meth:`ExternalTorque.torque_left`."""
        t_step = _finite("StepTorque", "t_step", self.t_step)
        return (np.asarray(t)[:, None] > t_step) * _per_joint("value", self.value, nv)


@dataclass
class SinusoidTorque(ExternalTorque):
    """τ_ext(t) = amplitude sin(2π frequency t + phase); frequency in [Hz]."""

    amplitude: object = 0.0
    frequency: object = 1.0
    phase: object = 0.0

    def __post_init__(self):
        for name in ("amplitude", "frequency", "phase"):
            _option("SinusoidTorque", name, getattr(self, name))

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        omega = 2 * math.pi * _per_joint("frequency", self.frequency, nv)
        angle = np.outer(t, omega) + _per_joint("phase", self.phase, nv)
        return _per_joint("amplitude", self.amplitude, nv) * np.sin(angle)


#: The most normal draws one stretch of a RandomTorque may need (400 MB at 8 bytes each).
MAX_DRAWS = 50_000_000
_STREAM_LOCK = threading.Lock()


@dataclass
class RandomTorque(ExternalTorque):
    """Seeded Gaussian torque, held constant over intervals of ``hold`` seconds.

    Its value on [k hold, (k+1) hold) is std · N(0, 1) from ``numpy.random.default_rng(seed)``;
    the same seed gives the same torque on any grid. ``std`` [N m] is finite and >= 0,
    ``hold`` [s] finite and > 0, ``seed`` an integer >= 0. The draws are made in order
    and kept from the last call on, so a long run sampled stretch after stretch costs
    draws in proportion to its length.
    """

    std: object = 0.0
    hold: float = 0.01
    seed: int = 0

    def __post_init__(self):
        _option("RandomTorque", "std", self.std, minimum=0.0)
        _finite("RandomTorque", "hold", self.hold, "hold > 0", positive=True)
        _seed("RandomTorque", self.seed)

    def torque(self, t, nv):
        """See :meth:`ExternalTorque.torque`."""
        return self._held(np.floor(np.asarray(t) / self._hold()), nv)

    def torque_left(self, t, nv):
        """See :meth:`ExternalTorque.torque_left`."""
        return self._held(np.maximum(np.ceil(np.asarray(t) / self._hold()) - 1, 0), nv)

    def _hold(self) -> float:
        return _finite("RandomTorque", "hold", self.hold, "hold > 0", positive=True)

    def _held(self, index, nv):
        std = _per_joint("std", self.std, nv)
        if not (std >= 0).all():
            raise InvalidInputError(f"RandomTorque: std must be >= 0; got {std.tolist()}")
        if index.size == 0:
            return np.zeros((0, nv))
        index = index.astype(np.int64)
        low, high = int(index.min()), int(index.max())
        if (high - low + 1) * nv > MAX_DRAWS:
            raise InvalidInputError(
                f"RandomTorque: hold = {self.hold:g} s needs {(high - low + 1) * nv} draws "
                f"for this stretch of time (more than {MAX_DRAWS}); a hold shorter than the "
                "integrator step only adds draws no stage sees")
        key = (_seed("RandomTorque", self.seed), nv)
        with _STREAM_LOCK:
            first, rows, rng = self._stream(key, low)
            end = first + len(rows)
            if high >= end:  # continue the stream: the same values as drawn in one piece
                rows = np.concatenate([rows, rng.standard_normal((high + 1 - end, nv))])
            rows = rows[low - first:]
            self.__dict__["_cache"] = (key, low, rows, rng)
        return std * rows[index - low]

    def _stream(self, key, low):
        """(first index, rows drawn from it on, generator), reused when it still covers ``low``."""
        cache = self.__dict__.get("_cache")
        if cache is not None and cache[0] == key and cache[1] <= low:
            return cache[1], cache[2], cache[3]
        return 0, np.zeros((0, key[1])), np.random.default_rng(key[0])


@dataclass
class SumTorque(ExternalTorque):
    """The sum of several external torques."""

    parts: list = field(default_factory=list)

    def __post_init__(self):
        if isinstance(self.parts, ExternalTorque) or not isinstance(self.parts, list | tuple):
            raise InvalidInputError(f"SumTorque: parts must be a list of external torques; got "
                                    f"{_got(self.parts)}")
        for i, part in enumerate(self.parts):
            if not isinstance(part, ExternalTorque):
                raise InvalidInputError(f"SumTorque: parts[{i}] must be an ExternalTorque "
                                        f"(ConstantTorque, StepTorque, ...); got "
                                        f"{type(part).__name__}")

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
    ``smoothing`` v_s [rad/s] keeps the right-hand side smooth for RK4. Checked where it is
    used (:func:`nftsmc_pin.sim.loop.simulate`, before the run): b, F_c >= 0, v_s > 0,
    finite real numbers, scalars or per joint.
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
            value = real_option("MeasurementNoise", name, getattr(self, name))
            if not (value >= 0).all():
                raise InvalidInputError(f"MeasurementNoise: {name} must be finite and >= 0; "
                                        f"got {getattr(self, name)!r}")
        _seed("MeasurementNoise", self.seed)

    def streams(self) -> tuple[np.random.Generator, np.random.Generator]:
        """The generators of n_q and n_v; successive draws continue each stream."""
        q_seed, v_seed = np.random.SeedSequence(_seed("MeasurementNoise", self.seed)).spawn(2)
        return np.random.default_rng(q_seed), np.random.default_rng(v_seed)

    def sampler(self, nv: int):
        """``draw(n) -> (noise_q, noise_v)``, each (n, nv): the next n samples of the streams.

        Successive calls continue the streams, so a run drawn in stretches gets the same
        noise as one drawn at once.
        """
        q_stream, v_stream = self.streams()
        q_std = per_joint("noise", "q_std", self.q_std, nv)
        v_std = per_joint("noise", "v_std", self.v_std, nv)

        def draw(n_steps: int) -> tuple[np.ndarray, np.ndarray]:
            return (q_stream.standard_normal((n_steps, nv)) * q_std,
                    v_stream.standard_normal((n_steps, nv)) * v_std)

        return draw

    def draw(self, n_steps: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """Noise samples (n_steps, nv) for q and for v."""
        return self.sampler(nv)(n_steps)
