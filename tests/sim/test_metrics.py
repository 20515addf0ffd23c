"""Metrics: hand-computed values on constructed runs, the error table, and one closed loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import InvalidInputError
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.metrics import PER_JOINT, Metrics, metrics
from nftsmc_pin.sim.reference import SinusoidReference
from nftsmc_pin.sim.result import Result


def run(e, tau=None, dt=1e-3, **settings):
    """A Result on the grid t_k = k dt from error (and torque) arrays (N,) or (N, nv)."""
    e = np.asarray(e, dtype=float)
    e = e[:, None] if e.ndim == 1 else e
    tau = np.zeros_like(e) if tau is None else np.asarray(tau, dtype=float)
    tau = tau[:, None] if tau.ndim == 1 else tau
    n, nv = e.shape
    zeros = np.zeros((n, nv))
    return Result(t=np.arange(n) * dt, q=e.copy(), v=zeros, tau=tau, q_ref=zeros, v_ref=zeros,
                  e=e, s=zeros, q_final=np.zeros(nv), v_final=np.zeros(nv),
                  settings={"dt": dt, "controller": "X", **settings})


def test_constant_error_and_torque():
    dt, n = 0.01, 200  # T = 2 s
    m = metrics(run(np.full((n, 2), [0.5, -0.2]), np.full((n, 2), [3.0, -4.0]), dt=dt))
    assert isinstance(m, Metrics)
    T, t_sum = n * dt, dt * n * (n - 1) / 2 * dt  # Σ t_k dt
    np.testing.assert_allclose(m.iae, [0.5 * T, 0.2 * T], rtol=1e-12)
    np.testing.assert_allclose(m.ise, [0.25 * T, 0.04 * T], rtol=1e-12)
    np.testing.assert_allclose(m.itae, [0.5 * t_sum, 0.2 * t_sum], rtol=1e-12)
    np.testing.assert_allclose(m.effort, [9.0 * T, 16.0 * T], rtol=1e-12)
    np.testing.assert_allclose(m.peak_torque, [3.0, 4.0])
    np.testing.assert_allclose(m.rms_torque, [3.0, 4.0], rtol=1e-12)
    np.testing.assert_array_equal(m.torque_variation, [0.0, 0.0])
    np.testing.assert_array_equal(m.high_frequency_share, [0.0, 0.0])  # constant τ
    np.testing.assert_array_equal(m.convergence_time, [np.inf, np.inf])  # |e| >= 1e-3
    assert m.duration == pytest.approx(T) and m.guard_share is None
    assert (m.tolerance, m.cutoff_hz, m.t_start) == (1e-3, 10.0, 0.0)
    assert all(getattr(m, name).shape == (2,) for name in PER_JOINT)


def test_ramp_error_known_integrals():
    # e = t on t_k = k dt: left sums Σ t_k dt and Σ t_k² dt, against the exact ∫ t, ∫ t²
    dt, n = 1e-3, 2000
    t = np.arange(n) * dt
    m = metrics(run(t, dt=dt))
    T = n * dt
    left_1 = dt**2 * n * (n - 1) / 2
    left_2 = dt**3 * (n - 1) * n * (2 * n - 1) / 6
    np.testing.assert_allclose(m.iae, left_1, rtol=1e-12)
    np.testing.assert_allclose(m.ise, left_2, rtol=1e-12)
    np.testing.assert_allclose(m.itae, left_2, rtol=1e-12)  # t |e| = t²
    # the left sum of an increasing f lies below the integral by about (f(T) − f(0)) dt / 2
    assert T**2 / 2 - m.iae[0] == pytest.approx(T * dt / 2, rel=1e-9)
    assert m.itae[0] == pytest.approx(T**3 / 3, rel=2 * dt / T)


@pytest.mark.parametrize(("frequency", "share"), [(1.0, 0.0), (50.0, 1.0)])
def test_pure_sine_share(frequency, share):
    dt, n = 1e-3, 1000  # 1 s: whole periods of both, resolution 1 Hz
    t = np.arange(n) * dt
    tau = 2.0 + 5.0 * np.sin(2 * math.pi * frequency * t)  # the mean is removed
    m = metrics(run(np.zeros(n), tau, dt=dt), cutoff_hz=10.0)
    assert m.high_frequency_share[0] == pytest.approx(share, abs=1e-12)


def test_mixed_sine_share_and_nyquist():
    dt, n = 1e-3, 2000
    t = np.arange(n) * dt
    a1, a2 = 3.0, 1.5
    tau = a1 * np.sin(2 * math.pi * 2.0 * t) + a2 * np.cos(2 * math.pi * 80.0 * t)
    m = metrics(run(np.zeros((n, 2)), np.column_stack([tau, (-1.0) ** np.arange(n)]), dt=dt))
    assert m.high_frequency_share[0] == pytest.approx(a2**2 / (a1**2 + a2**2), rel=1e-10)
    # a sample-to-sample alternation is all at the Nyquist limit 1 / (2 dt) = 500 Hz
    assert m.high_frequency_share[1] == pytest.approx(1.0, rel=1e-12)
    # a cutoff at the Nyquist limit leaves nothing above it
    m = metrics(run(np.zeros(n), (-1.0) ** np.arange(n), dt=dt), cutoff_hz=500.0)
    assert m.high_frequency_share[0] == 0.0


def test_square_wave_torque_variation():
    dt, n, half = 1e-3, 1000, 50  # ±A, switching every 50 samples: 19 jumps of 2A in 1 s
    amplitude = 7.0
    tau = amplitude * np.where((np.arange(n) // half) % 2 == 0, 1.0, -1.0)
    m = metrics(run(np.zeros(n), tau, dt=dt))
    jumps = n // half - 1
    assert m.torque_variation[0] == pytest.approx(jumps * 2 * amplitude / (n * dt), rel=1e-12)
    assert m.peak_torque[0] == amplitude and m.rms_torque[0] == pytest.approx(amplitude)
    assert m.effort[0] == pytest.approx(amplitude**2 * n * dt, rel=1e-12)
    # a 10 Hz square wave: its fundamental is at the 10 Hz cutoff, not above; the harmonics
    # 3, 5, 7 ... × 10 Hz carry 1 − 8/π² of the power
    assert m.high_frequency_share[0] == pytest.approx(1 - 8 / math.pi**2, rel=1e-2)


@pytest.mark.parametrize(("rate", "tolerance"), [(5.0, 1e-3), (2.0, 1e-2), (37.0, 1e-4)])
def test_convergence_time_of_exponential(rate, tolerance):
    dt, n = 1e-3, 5000
    t = np.arange(n) * dt
    e = np.column_stack([0.8 * np.exp(-rate * t), -np.exp(-rate * t)])
    m = metrics(run(e, dt=dt), tolerance=tolerance)
    expected = np.array([math.log(0.8 / tolerance), -math.log(tolerance)]) / rate
    # the first sample strictly inside the band: within one period after the crossing
    assert ((m.convergence_time >= expected) & (m.convergence_time < expected + dt)).all()


def test_convergence_time_cases():
    dt = 0.1
    joints = [
        [0.0, 0.0, 0.0, 0.0, 0.0],   # inside from the start -> 0
        [1.0, 1.0, 1.0, 1.0, 1.0],   # never -> inf
        [1.0, 0.0, 1.0, 0.0, 0.0],   # leaves again: only the final run counts -> t_3
        [0.0, 0.0, 0.0, 0.0, 1.0],   # ends outside -> inf
        [0.0, 0.0, 1e-3, 0.0, 0.0],  # |e| = tolerance is not below it -> t_3
        [2.0, 2.0, 2.0, 2.0, -1e-4],  # enters at the last sample -> t_4
    ]
    m = metrics(run(np.column_stack(joints), dt=dt), tolerance=1e-3)
    np.testing.assert_allclose(m.convergence_time, [0.0, np.inf, 0.3, np.inf, 0.3, 0.4])
    assert m.convergence_time[0] == 0.0
    nan_error = np.array([0.0, np.nan, 0.0])  # NaN is never inside the band
    assert metrics(run(nan_error, dt=dt)).convergence_time[0] == pytest.approx(0.2)


def test_never_converging_is_none_in_dict():
    m = metrics(run(np.column_stack([np.ones(10), np.zeros(10)]), np.ones((10, 2)), dt=0.1))
    assert m.convergence_time[0] == np.inf and m.convergence_time[1] == 0.0
    d = m.to_dict()
    assert d["convergence_time"] == [None, 0.0]
    assert list(d) == [*PER_JOINT, "duration", "t_start", "tolerance", "cutoff_hz",
                       "guard_share"]
    assert all(type(x) is float for x in d["iae"]) and type(d["duration"]) is float
    assert d["guard_share"] is None
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_metrics_is_frozen_and_read_only():
    m = metrics(run(np.ones(5), dt=0.1))
    with pytest.raises(AttributeError):
        m.iae = np.zeros(1)
    with pytest.raises(ValueError, match="read-only"):
        m.iae[0] = 0.0


def test_t_start_window():
    dt, n = 0.01, 300  # 3 s
    t = np.arange(n) * dt
    e = np.where(t < 1.0, 1.0, 0.25)  # a transient, then a constant error
    tau = np.where(t < 1.0, 10.0, -2.0)
    whole = metrics(run(e, tau, dt=dt))
    after = metrics(run(e, tau, dt=dt), t_start=1.0)
    assert after.duration == pytest.approx(2.0)
    assert after.t_start == 1.0
    assert after.iae[0] == pytest.approx(0.25 * 2.0, rel=1e-12)
    assert whole.iae[0] == pytest.approx(1.0 + 0.25 * 2.0, rel=1e-12)
    # ITAE keeps the run's clock: Σ_{t_k >= 1} 0.25 t_k dt
    assert after.itae[0] == pytest.approx(0.25 * dt * t[t >= 1.0 - 1e-12].sum(), rel=1e-12)
    assert after.peak_torque[0] == 2.0 and whole.peak_torque[0] == 10.0
    assert after.torque_variation[0] == 0.0
    assert whole.torque_variation[0] == pytest.approx(12.0 / 3.0)
    # t_start = k dt picks sample k, despite k * dt rounding (0.7 vs 70 * 0.01)
    assert metrics(run(e, tau, dt=dt), t_start=0.7).duration == pytest.approx(2.3)
    assert metrics(run(e, tau, dt=dt), t_start=0.695).duration == pytest.approx(2.3)
    # converged within the window: its first instant
    assert metrics(run(e, tau, dt=dt), t_start=1.5, tolerance=0.5).convergence_time[0] == 1.5
    last = metrics(run(e, tau, dt=dt), t_start=t[-1])
    assert last.duration == pytest.approx(dt) and last.torque_variation[0] == 0.0
    assert last.high_frequency_share[0] == 0.0


def test_guard_share_from_settings():
    e = np.zeros((100, 2))
    m = metrics(run(e, dt=0.01, controller="TSMC", calls=100, guard_hits=30))
    assert m.guard_share == pytest.approx(30 / 200)
    assert m.to_dict()["guard_share"] == pytest.approx(0.15)
    # other controllers record the counters too (always 0): not a TSMC run -> None
    assert metrics(run(e, dt=0.01, controller="NFTSMC", calls=100, guard_hits=0)).guard_share \
        is None
    # a TSMC run without the counters (e.g. the partial result of a diverged run)
    assert metrics(run(e, dt=0.01, controller="TSMC")).guard_share is None


BAD_INPUT = [
    ({"tolerance": 0.0}, r"tolerance must be a finite number > 0 \[rad\]; got 0\.0"),
    ({"tolerance": -1e-3}, r"tolerance must be a finite number > 0 \[rad\]; got -0\.001"),
    ({"tolerance": math.nan}, r"tolerance must be a finite number > 0 .*got nan"),
    ({"tolerance": "small"}, r"tolerance must be a finite number > 0 .*got 'small'"),
    ({"cutoff_hz": 0}, r"cutoff_hz must be a finite number > 0 \[Hz\]; got 0"),
    ({"cutoff_hz": -10.0}, r"cutoff_hz must be a finite number > 0 \[Hz\]; got -10\.0"),
    ({"cutoff_hz": True}, r"cutoff_hz must be a finite number > 0 \[Hz\]; got True"),
    ({"t_start": 5.0}, r"t_start must satisfy 0 <= t_start <= t_\(N-1\) = 0\.99 \[s\].*got 5\.0"),
    ({"t_start": 0.995}, r"t_start must satisfy 0 <= t_start <= t_\(N-1\) = 0\.99.*got 0\.995"),
    ({"t_start": -0.1}, r"t_start must satisfy 0 <= t_start .*got -0\.1"),
    ({"t_start": math.nan}, r"t_start must satisfy .*got nan"),
    ({"t_start": None}, r"t_start must be a number .*got None"),
]


@pytest.mark.parametrize(("kwargs", "message"), BAD_INPUT)
def test_bad_parameters(kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        metrics(run(np.zeros(100), dt=0.01), **kwargs)


def test_bad_results():
    with pytest.raises(InvalidInputError, match=r"result.t must hold at least one sample.*\(0,\)"):
        metrics(run(np.zeros((0, 2))))
    with pytest.raises(InvalidInputError, match=r"settings\['dt'\] must be a finite number > 0"):
        metrics(run(np.zeros(3), dt=0.0))
    no_dt = run(np.zeros(3))
    del no_dt.settings["dt"]
    with pytest.raises(InvalidInputError, match=r"must hold the control period 'dt'.*None"):
        metrics(no_dt)
    mismatch = run(np.zeros((4, 2)))
    mismatch.tau = np.zeros((4, 3))
    with pytest.raises(InvalidInputError, match=r"result.tau must have the shape .*\(4, 3\)"):
        metrics(mismatch)
    with pytest.raises(InvalidInputError, match=r"result must be a Result \(nftsmc_pin.Result"):
        metrics({"t": [0.0]})


def test_closed_loop_computed_torque_iae():
    # nominal computed torque: each joint's error follows ë + 20 ė + 100 e = 0, critically
    # damped at ω = 10 rad/s: from rest, e(t) = e0 (1 + 10 t) e^(−10 t), ∫|e| = e0 · 2/ω
    model = nf.load_model(nf.paper_urdf())
    e0 = -0.1
    q0 = np.array([0.3, -0.4])
    reference = SinusoidReference(offset=q0 - e0, amplitude=0.0)
    result = simulate(model, nf.ComputedTorque(model, kp=100, kd=20), reference, q0,
                      np.zeros(model.nv), 3.0, 1e-3)
    m = metrics(result, tolerance=1e-3)
    np.testing.assert_allclose(m.iae, abs(e0) * 0.2, rtol=0.02)
    # the analytic crossing of |e| = 1e-3: (1 + 10 t) e^(−10 t) = 1e-2
    t = np.linspace(0.0, 3.0, 300001)
    crossing = t[np.argmax((1 + 10 * t) * np.exp(-10 * t) < 1e-2)]
    np.testing.assert_allclose(m.convergence_time, crossing, atol=0.02)
    assert m.guard_share is None and m.duration == pytest.approx(3.0)
