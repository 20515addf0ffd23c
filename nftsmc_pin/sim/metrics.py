r"""Performance metrics of a closed-loop run: tracking, effort, chattering, convergence.

:func:`metrics` reduces one :class:`~nftsmc_pin.sim.loop.Result` to per-joint numbers
(a :class:`Metrics`), the quantities behind tables such as Table II of Chaouech et al.,
"Scalar Sign Function-Based NFTSMC for 2-DOF Robotic Arms" (IAE, control effort).

Window. Every metric uses the samples t_k >= ``t_start`` only (to within 10⁻⁹ dt, so
that ``t_start = k dt`` selects sample k despite rounding); the window has N_w samples and
lasts T = N_w dt. Time-weighted quantities (ITAE, the convergence time) use the run's
clock t_k, not the time since ``t_start``.

Integral rule. Every integral is the left Riemann sum on the control grid,

.. math::

    \int f \, dt \approx \sum_k f(t_k) \, dt .

It is exact for the torque, which the zero-order hold keeps constant over each period
[t_k, t_k + dt), and first-order accurate for the continuous error. The trapezoid rule
would differ from it by (f_{N−1} − f_0) dt / 2 (for the window's first and last samples).

Thinned runs. A run simulated with ``record_every = r > 1`` holds every r-th instant only;
its metrics are then the same sums over the recorded samples with the spacing r dt in
place of dt (``dt`` below means :attr:`~nftsmc_pin.sim.loop.Result.sample_period`): the
integrals become left Riemann sums with step r dt, estimates of the full run's (no longer
exact for the torque, which changes every dt); peak torque, convergence time and the
torque variation only see the recorded instants (the variation can only be lower than the
full run's); the spectrum's Nyquist limit is 1/(2 r dt), so torque chattering faster than
that is aliased into lower bins. Use r = 1 (the default) for the numbers of a paper.

The metrics are NumPy reductions over the whole arrays (no Python loop over samples), so
a Monte Carlo study can call :func:`metrics` thousands of times. NaN in the arrays is not
rejected: it propagates into the sums (and a NaN error never counts as converged). Sums
beyond float64's range (torques near 1e154 and more) are ``inf``, without a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..checks import _got, jsonable, positive_number, real_array
from ..exceptions import InvalidInputError
from .result import Result

__all__ = ["Metrics", "metrics"]

#: The per-joint fields of :class:`Metrics`, in order.
PER_JOINT = (
    "iae",
    "ise",
    "itae",
    "effort",
    "peak_torque",
    "rms_torque",
    "torque_variation",
    "high_frequency_share",
    "convergence_time",
)


@dataclass(frozen=True, eq=False)
class Metrics:
    r"""The metrics of one run, per joint (float64 arrays of length nv, read-only).

    With e the tracking error [rad] (or [m]) and τ the applied torque [N m] (or [N]) on the
    window's samples t_k, k = 0 .. N_w − 1, T = N_w dt:

    .. math::

        \mathrm{IAE} = \sum_k |e_k| \, dt, \quad
        \mathrm{ISE} = \sum_k e_k^2 \, dt, \quad
        \mathrm{ITAE} = \sum_k t_k |e_k| \, dt, \quad
        \mathrm{effort} = \sum_k \tau_k^2 \, dt,

    .. math::

        \mathrm{TV} = \frac{1}{T} \sum_k |\tau_{k+1} - \tau_k|, \qquad
        \mathrm{HF} = \frac{\sum_{f_j > f_c} P(f_j)}{\sum_{f_j > 0} P(f_j)},

    where P is the one-sided power spectrum of τ − mean(τ) (numpy's ``rfft``; the bins
    strictly between 0 and Nyquist counted twice). Its frequency resolution is 1/T and its
    Nyquist limit 1/(2 dt): a ``cutoff_hz`` at or above the Nyquist limit gives a share of 0.

    Attributes:
        iae: integral of |e| [rad s].
        ise: integral of e² [rad² s].
        itae: integral of t |e| [rad s²], with t the run's clock.
        effort: integral of τ², the paper's "control effort" [N² m² s].
        peak_torque: max |τ| [N m].
        rms_torque: sqrt(mean τ²) [N m].
        torque_variation: total variation of τ per second, Σ |τ_{k+1} − τ_k| / T [N m / s];
            a chattering index (0 for a single sample).
        high_frequency_share: the share of τ's power above ``cutoff_hz``, in [0, 1]; a
            chattering index (0 when τ is constant on the window).
        convergence_time: the earliest t_k after which |e| < ``tolerance`` holds up to the
            end of the run (the first sample of that final run) [s]; the window's first
            instant (0 for the whole run) if it holds throughout, ``inf`` if the last sample
            is not below the tolerance.
        duration: T = N_w dt, the window's length [s] (up to the run's end when the last
            recorded sample stands for fewer than r periods, see the module docstring).
        t_start: the requested start of the window [s].
        tolerance: the convergence tolerance on |e| [rad].
        cutoff_hz: the frequency above which torque power counts as chattering [Hz].
        guard_share: for TSMC runs, the share of joint-steps where the singularity guard
            acted, guard_hits / (calls nv), over the whole run whatever ``t_start``; None for
            other controllers or when the run did not record the counters.
    """

    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    effort: np.ndarray
    peak_torque: np.ndarray
    rms_torque: np.ndarray
    torque_variation: np.ndarray
    high_frequency_share: np.ndarray
    convergence_time: np.ndarray
    duration: float
    t_start: float
    tolerance: float
    cutoff_hz: float
    guard_share: float | None = None

    def to_dict(self) -> dict:
        """The metrics as JSON-ready plain Python.

        Per-joint fields become lists of floats, scalars floats; every non-finite value
        (``inf``: a joint that never converged; NaN from a NaN input) becomes None, so that
        ``json.dumps(m.to_dict(), allow_nan=False)`` works. ``guard_share`` stays None when
        it does not apply.

        Returns:
            A dict keyed by field name, in field order.
        """
        return jsonable({item.name: getattr(self, item.name) for item in fields(self)})


def _arrays(result: Result) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """t, e, tau as float64 arrays, their spacing (dt r) and the last sample's span, checked.

    The span is r dt, or the m dt (m < r) left of the run after the last recorded instant
    (``settings["steps"]`` N, see the module docstring).
    """
    if not isinstance(result, Result):
        raise InvalidInputError(f"result must be a Result (nftsmc_pin.Result, what simulate "
                                f"returns); got {type(result).__name__}")
    try:
        dt = result.dt
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(f"result.settings must hold the control period 'dt' [s]; "
                                f"got {result.settings.get('dt')!r}") from exc
    dt = positive_number("", "result.settings['dt']", dt, "s")
    every = result.settings.get("record_every", 1)
    if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
        raise InvalidInputError(f"result.settings['record_every'] must be an integer >= 1; "
                                f"got {every!r}")
    period, dt = dt, dt * int(every)  # the control period, the recorded samples' spacing
    t, e, tau = (_real(f"result.{name}", getattr(result, name)) for name in ("t", "e", "tau"))
    if t.ndim != 1 or t.size == 0:
        raise InvalidInputError(f"result.t must hold at least one sample (shape (N,), N >= 1); "
                                f"got shape {t.shape}")
    n = t.size
    if e.ndim != 2 or e.shape[0] != n or e.shape[1] == 0:
        raise InvalidInputError(f"result.e must have shape (N, nv) = ({n}, nv >= 1); "
                                f"got shape {e.shape}")
    if tau.shape != e.shape:
        raise InvalidInputError(f"result.tau must have the shape of result.e {e.shape}; "
                                f"got shape {tau.shape}")
    return t, e, tau, dt, _last_span(result.settings.get("steps"), t[-1], period, int(every))


def _last_span(steps, t_last: float, period: float, every: int) -> float:
    """The time the last recorded sample stands for [s]: r dt, clipped at the run's end N dt."""
    if every == 1 or isinstance(steps, bool) or not isinstance(steps, int | np.integer):
        return every * period
    left = int(steps) - round(t_last / period)  # control periods from t_last to the end
    return (left if 1 <= left < every else every) * period


def _real(name: str, value) -> np.ndarray:
    array = real_array(value)
    if array is None:  # complex: NumPy would drop the imaginary part with a warning
        raise InvalidInputError(f"{name} must hold real numbers; got {_got(value)}")
    return array


def _guard_share(settings: dict, nv: int) -> float | None:
    if settings.get("controller") != "TSMC":
        return None
    calls, hits = settings.get("calls"), settings.get("guard_hits")
    if calls is None or hits is None or calls <= 0:
        return None
    return float(hits) / (float(calls) * nv)


def _high_frequency_share(tau: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """Per row of ``tau`` (nv, N): the share of its power strictly above ``cutoff_hz``."""
    n = tau.shape[1]
    spectrum = np.fft.rfft(tau - tau.mean(axis=1, keepdims=True), axis=1)
    power = spectrum.real**2 + spectrum.imag**2
    power[:, 1:] *= 2.0  # one-sided: the negative frequencies folded in
    if n % 2 == 0:
        power[:, -1] *= 0.5  # the Nyquist bin has no mirror
    frequency = np.fft.rfftfreq(n, dt)  # [Hz], resolution 1 / (n dt)
    total = power[:, 1:].sum(axis=1)  # bin 0 is f = 0, the only one not > 0
    high = power[:, frequency > cutoff_hz].sum(axis=1)
    constant = (tau.max(axis=1) == tau.min(axis=1)) | (total == 0)
    return np.where(constant, 0.0, high / np.where(constant, 1.0, total))


def _convergence_time(t: np.ndarray, e: np.ndarray, tolerance: float) -> np.ndarray:
    """Per row of ``e`` (nv, N): t_k of the first sample of the final run of |e| < tolerance.

    ``inf`` where the last sample is not below the tolerance.
    """
    outside = ~(np.abs(e) < tolerance)  # NaN counts as outside
    n = e.shape[1]
    last_outside = n - 1 - np.argmax(outside[:, ::-1], axis=1)  # valid where outside.any()
    first_inside = np.where(outside.any(axis=1), last_outside + 1, 0)
    converged = ~outside[:, -1]
    return np.where(converged, t[np.minimum(first_inside, n - 1)], np.inf)


def convergence_time(t, values, tolerance: float) -> np.ndarray:
    """Per column of ``values`` (N, nv): the first t_k from which |value| < tolerance holds.

    ``inf`` for a column whose last sample is not below the tolerance; NaN counts as outside.
    """
    return _convergence_time(np.asarray(t), np.ascontiguousarray(np.asarray(values).T),
                             tolerance)


def metrics(
    result: Result,
    *,
    tolerance: float = 1e-3,
    cutoff_hz: float = 10.0,
    t_start: float = 0.0,
) -> Metrics:
    """Compute the :class:`Metrics` of a closed-loop run.

    Args:
        result: the run (from :func:`~nftsmc_pin.sim.loop.simulate`, or built by hand:
            ``t``, ``e``, ``tau`` and ``settings["dt"]`` are used, and ``settings``'
            ``controller``, ``calls``, ``guard_hits`` for ``guard_share``).
        tolerance: the band |e| < tolerance of the convergence time, > 0 [rad] (or [m]).
        cutoff_hz: the frequency above which torque power counts as chattering, > 0 [Hz].
        t_start: use only the samples t_k >= t_start, 0 <= t_start <= t_{N−1} [s]
            (e.g. to measure after the transient).

    Returns:
        The metrics, per joint.

    Raises:
        InvalidInputError: the run has no sample or inconsistent shapes, or ``dt``,
            ``tolerance``, ``cutoff_hz`` or ``t_start`` violates its constraint (the message
            names the parameter, the constraint and the value).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _metrics(result, tolerance, cutoff_hz, t_start)


def _integral(dt: float, last: float):
    """The left Riemann sum Σ_k f_k w_k of rows (nv, N): w_k = dt, the last one ``last``."""
    def integral(f: np.ndarray) -> np.ndarray:
        total = f.sum(axis=1) * dt
        return total if last == dt else total - f[:, -1] * (dt - last)
    return integral


def _metrics(result, tolerance, cutoff_hz, t_start) -> Metrics:
    t, e, tau, dt, last = _arrays(result)
    tolerance = positive_number("", "tolerance", tolerance, "rad")
    cutoff_hz = positive_number("", "cutoff_hz", cutoff_hz, "Hz")
    if isinstance(t_start, bool) or not isinstance(t_start, int | float | np.integer
                                                   | np.floating):
        raise InvalidInputError(f"t_start must be a number with 0 <= t_start <= t_(N-1) = "
                                f"{t[-1]:g} [s]; got {t_start!r}")
    t_start = float(t_start)
    if not (0.0 <= t_start <= t[-1] + 1e-9 * dt):
        raise InvalidInputError(f"t_start must satisfy 0 <= t_start <= t_(N-1) = {t[-1]:g} "
                                f"[s] (the last control instant); got {t_start!r}")
    if t_start > 0.0:
        first = int(np.searchsorted(t, t_start - 1e-9 * dt, side="left"))
        t, e, tau = t[first:], e[first:], tau[first:]

    e = np.ascontiguousarray(e.T)  # (nv, N): NumPy reduces along the last axis far faster
    tau = np.ascontiguousarray(tau.T)
    abs_e = np.abs(e)
    tau_sq = tau * tau
    integral = _integral(dt, last)
    duration = t.size * dt - (dt - last)  # [s], the window up to the run's end
    effort = integral(tau_sq)
    values = {
        "iae": integral(abs_e),  # [rad s]
        "ise": integral(e * e),  # [rad^2 s]
        "itae": integral(abs_e * t) if last != dt else (abs_e @ t) * dt,  # [rad s^2]
        "effort": effort,  # [N^2 m^2 s]
        "peak_torque": np.abs(tau).max(axis=1),  # [N m]
        "rms_torque": np.sqrt(tau_sq.mean(axis=1) if last == dt else effort / duration),
        "torque_variation": np.abs(np.diff(tau, axis=1)).sum(axis=1) / duration,  # [N m / s]
        "high_frequency_share": _high_frequency_share(tau, dt, cutoff_hz),  # [-]
        "convergence_time": _convergence_time(t, e, tolerance),  # [s]
    }
    for array in values.values():
        array.setflags(write=False)
    return Metrics(
        **values,
        duration=float(duration),
        t_start=t_start,
        tolerance=tolerance,
        cutoff_hz=cutoff_hz,
        guard_share=_guard_share(result.settings, e.shape[0]),
    )
