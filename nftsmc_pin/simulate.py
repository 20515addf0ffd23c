"""The closed loop: a digital controller (zero-order hold) driving an RK4-integrated plant.

At each control instant t_k = k dt the controller reads the (optionally noisy) state and
the reference, and its torque τ_k is held over [t_k, t_k + dt). The plant, a Pinocchio
model that may differ from the controller's nominal one, is integrated by classic RK4
(:mod:`nftsmc_pin.integrator`) with ``substeps`` steps of dt/substeps per control period,
on the manifold (``pin.integrate``), so continuous joints work. The plant's input is
τ_k (clipped at the actuator limits if given) + τ_ext(t) + τ_friction(v).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import integrator
from ._validation import as_vector, effort_limits, jsonable, per_joint
from .controllers.base import Controller, _kernels
from .disturbance import ExternalTorque, Friction, MeasurementNoise
from .exceptions import (
    DiscretizationWarning,
    InvalidInputError,
    NonFiniteInputError,
    NumericalError,
    SimulationDivergedError,
)
from .reference import Reference

_ARRAYS = ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s")


@dataclass
class Result:
    """One closed-loop run on the control grid t_k = k dt, k = 0 .. N−1.

    Attributes:
        t: control instants (N,) [s].
        q, v: plant state at t_k, (N, nq) and (N, nv) [rad], [rad/s].
        tau: torque applied over [t_k, t_k + dt), after actuator saturation (N, nv) [N m].
        q_ref, v_ref: the reference at t_k, (N, nq) and (N, nv).
        e: tracking error q_k ⊖ q_ref,k of the true state (N, nv) [rad].
        s: the controller's sliding variable at t_k (from the state it measured) (N, nv).
        q_final, v_final: the state at t_N = N dt.
        settings: what produced the run (controller, gains, dt, substeps, ...), JSON-able.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    e: np.ndarray
    s: np.ndarray
    q_final: np.ndarray
    v_final: np.ndarray
    settings: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return float(self.settings["dt"])

    def save(self, path: str | os.PathLike, *, compress: bool = False) -> Path:
        """Write the run to an ``.npz`` file (NumPy's zip of ``.npy`` arrays), every sample kept.

        The arrays (``t``, ``q``, ``v``, ``tau``, ``q_ref``, ``v_ref``, ``e``, ``s``,
        ``q_final``, ``v_final``) and the settings (a JSON string) are stored as they are:
        uncompressed by default, because these samples barely compress (a 10 kHz, 20 s run
        of the paper's arm: 24 MB raw, 18.8 MB deflated) and deflating them costs most of a
        second per run. ``compress=True`` deflates each array at zlib level 1 (NumPy's
        ``savez_compressed`` uses level 6, which is no smaller on such data and half as
        slow again). Either file is read by :meth:`load` and by ``numpy.load``. The file is
        written under a temporary name and renamed when complete, so an interrupted write
        never leaves a truncated file at ``path``.

        Args:
            path: the file; ``.npz`` is appended unless the name ends with it.
            compress: deflate the arrays (smaller file, slower write).

        Returns:
            The path written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        arrays = {name: getattr(self, name) for name in (*_ARRAYS, "q_final", "v_final")}
        arrays["settings"] = np.array(json.dumps(self.settings))
        _write_npz(path, arrays, compress)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """Read a run written by :meth:`save`, compressed or not (and files of earlier versions).

        Raises:
            InvalidInputError: the file is not a run written by :meth:`save` (an array or
                the settings is missing, or the settings are not JSON).
        """
        names = (*_ARRAYS, "q_final", "v_final", "settings")
        try:
            archive = np.load(path, allow_pickle=False)
        except ValueError as exc:  # not an .npy/.npz file (NumPy then takes it for a pickle)
            raise InvalidInputError(f"{path} is not a run written by Result.save: {exc}") from None
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise InvalidInputError(f"{path} is not a run written by Result.save: it holds one "
                                    "array, not an .npz archive")
        with archive:
            missing = [name for name in names if name not in archive.files]
            if missing:
                raise InvalidInputError(f"{path} is not a run written by Result.save: it has "
                                        f"no {', '.join(missing)} (it holds {archive.files})")
            fields = {name: archive[name] for name in names[:-1]}
            text = str(archive["settings"])
        try:
            settings = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InvalidInputError(f"{path}: its settings are not JSON ({exc})") from None
        return cls(**fields, settings=settings)

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write one row per control instant: t, then q, v, tau, q_ref, v_ref, e, s per joint."""
        path = Path(path)
        columns, blocks = ["t"], [self.t[:, None]]
        for name in _ARRAYS[1:]:
            block = getattr(self, name)
            columns += [f"{name}_{i}" for i in range(block.shape[1])]
            blocks.append(block)
        with path.open("w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(columns)
            writer.writerows(np.hstack(blocks).tolist())
        return path


def _write_npz(path: Path, arrays: dict[str, np.ndarray], compress: bool) -> None:
    """Write ``arrays`` as ``path`` (the ``.npz`` layout of ``numpy.savez``), atomically.

    ZIP_STORED without ``compress``; ZIP_DEFLATED at zlib level 1 with it. Written to a
    new temporary file in the same folder (with the usual permissions), then renamed over
    ``path``.
    """
    import secrets
    import zipfile

    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    try:
        with temporary.open("xb") as stream, zipfile.ZipFile(
                stream, "w", compression=compression, compresslevel=1 if compress else None,
                allowZip64=True) as archive:
            for name, value in arrays.items():
                with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            temporary.unlink()
        raise


def warn_if_undersampled(controller, dt: float) -> None:
    """Warn (:class:`DiscretizationWarning`) when ``controller`` is unstable sampled at dt."""
    ratio = getattr(controller, "sampling_ratio", None)
    if ratio is not None and ratio(dt) >= 2.0:
        warnings.warn(
            f"{controller.name}: dt K/phi = {ratio(dt):.3g} >= 2 at dt = {dt:g} s: its boundary "
            "layer is unstable when sampled this slowly, and its torque will chatter (switch "
            f"sign every period); dt < {2 * dt / ratio(dt):.3g} s keeps it stable",
            DiscretizationWarning, stacklevel=3)


class _PassiveController:
    """Zero torque: free motion of the plant (``controller=None``)."""

    name = "passive"

    def __init__(self, nv: int):
        self._zero = np.zeros(nv)

    def compute(self, q, v, q_ref, v_ref, a_ref):
        return self._zero


def disturbance_grid(disturbance: ExternalTorque, first: int, stop: int, h: float,
                     nv: int) -> np.ndarray:
    """τ_ext at the RK4 stage times of the integrator steps ``first`` to ``stop - 1`` (length h).

    Three rows per step g: τ_ext(g h), τ_ext(g h + h/2) and the left limit τ_ext((g+1) h⁻),
    so that a torque that jumps on a step boundary acts from that boundary on.
    """
    g = np.arange(first, stop)
    grid = np.empty((3 * len(g), nv))
    grid[0::3] = disturbance.torque(g * h, nv)
    grid[1::3] = disturbance.torque(g * h + h / 2, nv)
    grid[2::3] = disturbance.torque_left((g + 1) * h, nv)
    return grid


def friction_rows(friction: Friction | None, nv: int) -> np.ndarray:
    """(3, nv): viscous b, Coulomb F_c and smoothing v_s of ``friction`` (none: 0, 0, 1).

    Raises:
        InvalidInputError: negative coefficients, a non-positive smoothing, wrong sizes.
    """
    rows = np.zeros((3, nv))
    rows[2] = 1.0
    if friction is None:
        return rows
    rows[0] = per_joint("friction", "viscous", friction.viscous, nv)
    rows[1] = per_joint("friction", "coulomb", friction.coulomb, nv)
    rows[2] = per_joint("friction", "smoothing", friction.smoothing, nv)
    for row, name, ok in ((0, "viscous", rows[0] >= 0), (1, "coulomb", rows[1] >= 0),
                          (2, "smoothing", rows[2] > 0)):
        if not ok.all():
            constraint = "> 0" if name == "smoothing" else ">= 0"
            raise InvalidInputError(f"friction {name} must be {constraint}; got "
                                    f"{rows[row].tolist()}")
    return rows


class _CheckedController:
    """A user's controller, with each torque checked for size and finiteness."""

    def __init__(self, controller, nv: int):
        self.inner, self.nv = controller, nv
        self.name = getattr(controller, "name", type(controller).__name__)
        self.gains = getattr(controller, "gains", {})

    def compute(self, q, v, q_ref, v_ref, a_ref):
        tau = self.inner.compute(q, v, q_ref, v_ref, a_ref)
        try:
            return as_vector("the controller's torque tau", tau, self.nv)
        except NonFiniteInputError as exc:
            raise NumericalError(str(exc)) from exc


def check_models(plant: pin.Model, controller) -> None:
    """Refuse a controller whose model (if it has one) is not the plant's size."""
    model = getattr(controller, "model", None)
    if model is not None and (model.nq, model.nv) != (plant.nq, plant.nv):
        raise InvalidInputError(f"the controller's model (nq = {model.nq}, nv = {model.nv}) "
                                f"does not match the plant (nq = {plant.nq}, nv = {plant.nv})")


def _check_grid(duration: float, dt: float, substeps: int) -> int:
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise InvalidInputError(f"dt must be a positive number of seconds; got {dt!r}")
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise InvalidInputError(f"duration must be a positive number of seconds; got {duration!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise InvalidInputError(f"substeps must be an integer >= 1; got {substeps!r}")
    steps = round(duration / dt)
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidInputError(f"duration ({duration} s) must be a whole number of control "
                                f"periods dt ({dt} s)")
    return steps


def simulate(
    plant: pin.Model,
    controller,
    reference: Reference | None,
    q0,
    v0,
    duration: float,
    dt: float,
    *,
    substeps: int = 1,
    disturbance: ExternalTorque | None = None,
    friction: Friction | None = None,
    noise: MeasurementNoise | None = None,
    actuator_limit=None,
    velocity_bound: float = 1e4,
    progress: Callable[[int, int], None] | None = None,
) -> Result:
    """Run the closed loop for ``duration`` seconds.

    Args:
        plant: the simulated robot (may differ from ``controller.model``).
        controller: any object with ``compute(q, v, q_ref, v_ref, a_ref) -> tau`` (the
            library's controllers), or None for zero torque (free motion).
        reference: the trajectory to track; None holds q0 with zero velocity.
        q0: initial configuration (size nq).
        v0: initial velocity (size nv).
        duration: simulated time [s], a whole number of control periods.
        dt: control period [s] (zero-order hold).
        substeps: RK4 steps per control period (the integrator step is dt / substeps).
        disturbance: external torque τ_ext(t) added to the plant's input.
        friction: joint friction of the plant, unknown to the controller.
        noise: measurement noise on the state the controller sees.
        actuator_limit: None, ``"urdf"`` (the plant's effort limits, 0 meaning unlimited)
            or limits [N m]; the applied torque is clipped to ±limit.
        velocity_bound: a run whose joint speed exceeds this [rad/s] is stopped as diverged.
        progress: called as ``progress(k, N)`` about every 1 % of the run.

    Returns:
        The recorded :class:`Result`.

    Raises:
        InvalidInputError: bad arguments (sizes, grid, limits).
        SimulationDivergedError: the state left the finite range or the velocity bound, or
            the controller overflowed; it carries the time, the joint, the state and the
            partial result.
    """
    steps = _check_grid(duration, dt, substeps)
    nq, nv = plant.nq, plant.nv
    warn_if_undersampled(controller, dt)
    if controller is None:
        controller = _PassiveController(nv)
    elif not isinstance(controller, Controller):
        controller = _CheckedController(controller, nv)
    check_models(plant, getattr(controller, "inner", controller))
    q = as_vector("q0", q0, nq).copy()
    as_vector("v0", v0, nv)
    t = np.arange(steps) * dt
    if reference is None:
        q_ref, v_ref, a_ref = np.tile(q, (steps, 1)), np.zeros((steps, nv)), np.zeros((steps, nv))
    else:
        q_ref, v_ref, a_ref = reference.sample(plant, t)
    h = dt / substeps
    if disturbance is not None:
        ext = disturbance_grid(disturbance, 0, steps * substeps, h, nv)
        stride = 1
    else:
        ext, stride = np.zeros((1, nv)), 0
    work = np.zeros((integrator.WORK_ROWS, nv))
    rows = friction_rows(friction, nv)
    work[integrator.VISCOUS], work[integrator.COULOMB], work[integrator.SMOOTHING] = rows
    noise_q, noise_v = noise.draw(steps, nv) if noise is not None else (None, None)
    limit = effort_limits("simulate", "actuator_limit", plant, actuator_limit)
    floor = None if limit is None else -limit
    vector_space = nq == nv

    log = np.zeros((steps, nq + 3 * nv))  # q | v | tau | s per row
    s_row = (controller._out[_kernels().S] if isinstance(controller, Controller)
             else np.zeros(nv))
    data = plant.createData()
    vs, dq, taus = (work[r] for r in (integrator.VS, integrator.DQ, integrator.TAUS))
    # The state: on vector-space models q is a row of the work array the kernels update.
    v = work[integrator.V]
    v[:] = as_vector("v0", v0, nv)
    if vector_space:
        work[integrator.Q] = q
        q = work[integrator.Q]
    qs = work[integrator.QS] if vector_space else None
    compute, aba, integrate = controller.compute, pin.aba, pin.integrate
    # ABA in the WORLD convention, as pin.abaInParallel: the batched engine's runs are then
    # bit for bit the same as these (with LOCAL they differ by rounding, which chaotic
    # chattering, e.g. TSMC's at 1 kHz, amplifies).
    world = pin.Convention.WORLD
    begin, stage, finish = integrator.rk4_begin, integrator.rk4_stage, integrator.rk4_finish
    report_every = max(1, steps // 100)
    counters = {name: int(getattr(controller, name)) for name in ("calls", "guard_hits")
                if hasattr(controller, name)}

    def diverged(k, message, joint=None):
        partial = _result(plant, log, t, q_ref, v_ref, k, q, v, _settings())
        name = plant.names[_joint_of_dof(plant, joint)] if joint is not None else None
        error = SimulationDivergedError(
            f"simulation diverged at t = {k * dt:.6g} s"
            f"{'' if name is None else f', joint {name!r}'}:"
            f" {message}; q = {q.tolist()}, v = {v.tolist()}",
            time=k * dt, joint=name, q=q.copy(), v=v.copy(), result=partial)
        return error

    def _settings():
        return jsonable({
            "controller": getattr(controller, "name", type(controller).__name__),
            "gains": getattr(controller, "gains", {}),
            "dt": dt, "substeps": substeps, "duration": duration, "steps": steps,
            "plant": plant.name, "nq": nq, "nv": nv,
            "disturbance": repr(disturbance), "friction": repr(friction), "noise": repr(noise),
            "actuator_limit": limit,
            "q0": as_vector("q0", q0, nq), "v0": as_vector("v0", v0, nv),
        })

    substep_range = range(substeps)
    for k, (q_ref_k, v_ref_k, a_ref_k) in enumerate(zip(q_ref, v_ref, a_ref, strict=True)):
        if noise_q is None:
            q_meas, v_meas = q, v
        else:
            q_meas = q + noise_q[k] if vector_space else integrate(plant, q, noise_q[k])
            v_meas = v + noise_v[k]
        try:
            tau = compute(q_meas, v_meas, q_ref_k, v_ref_k, a_ref_k)
        except NumericalError as exc:
            raise diverged(k, f"the controller failed: {exc}") from exc
        if limit is not None:  # a new array: tau may be the controller's own
            tau = np.maximum(np.minimum(tau, limit), floor)
        for sub in substep_range:
            row = 3 * (k * substeps + sub) * stride
            begin(work, q, tau, s_row, log, k if sub == 0 else -1, ext, row, vector_space)
            acc = aba(plant, data, qs if vector_space else q, vs, taus, world)
            stage(0, h, work, acc, ext, row + stride, vector_space)
            acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs, taus,
                      world)
            stage(1, h, work, acc, ext, row + stride, vector_space)
            acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs, taus,
                      world)
            stage(2, h, work, acc, ext, row + 2 * stride, vector_space)
            acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs, taus,
                      world)
            bad = finish(h, work, acc, vector_space, velocity_bound)
            if not vector_space:
                q = integrate(plant, q, dq)
            if bad >= 0:
                raise diverged(k + 1, "state not finite or beyond the velocity bound "
                               f"({velocity_bound:g} rad/s)", joint=bad)
        if progress is not None and k % report_every == 0:
            progress(k, steps)
    if progress is not None:
        progress(steps, steps)
    return _result(plant, log, t, q_ref, v_ref, steps, q, v, _settings(), controller, counters)


def _result(plant, log, t, q_ref, v_ref, n, q, v, settings, controller=None,
            counters=None) -> Result:
    """Assemble a Result from the first ``n`` logged rows."""
    nq, nv = plant.nq, plant.nv
    columns = np.split(log[:n], [nq, nq + nv, nq + 2 * nv], axis=1)
    q_log, v_log, tau_log, s_log = (np.ascontiguousarray(c) for c in columns)
    if plant.nq == plant.nv:
        e = q_log - q_ref[:n]
    else:
        e = np.array([pin.difference(plant, r, x) for r, x in zip(q_ref[:n], q_log, strict=True)])
        e = e.reshape(n, plant.nv)
    if counters is not None:  # this run's share of the controller's counters
        for name, before in counters.items():
            settings[name] = int(getattr(controller, name)) - before
    return Result(t=t[:n], q=q_log, v=v_log, tau=tau_log, q_ref=q_ref[:n],
                  v_ref=v_ref[:n], e=e, s=s_log, q_final=np.array(q, dtype=float),
                  v_final=np.array(v, dtype=float), settings=settings)


def _joint_of_dof(model: pin.Model, dof: int) -> int:
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        if joint.idx_v <= dof < joint.idx_v + joint.nv:
            return joint_id
    return 0
