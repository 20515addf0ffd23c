"""The closed loop: a digital controller (zero-order hold) driving an RK4-integrated plant.

At each control instant t_k = k dt the controller reads the (optionally noisy) state and
the reference, and its torque τ_k is held over [t_k, t_k + dt). The plant, a Pinocchio
model that may differ from the controller's nominal one, is integrated by classic RK4
(:mod:`nftsmc_pin.integrator`) with ``substeps`` steps of dt/substeps per control period,
on the manifold (``pin.integrate``), so continuous joints work. The plant's input is
τ_k (clipped at the actuator limits if given) + τ_ext(t) + τ_friction(v).

By default the plant also has the joint dynamics its URDF declares: Pinocchio reads each
joint's ``<dynamics damping="b" friction="F_c"/>`` into ``model.damping`` and
``model.friction`` (``pin.aba`` does not apply them), and :func:`simulate` adds them to
τ_friction as viscous damping −b v and Coulomb friction −F_c tanh(v / v_s), the same
law as :class:`~nftsmc_pin.disturbance.Friction` (see :func:`plant_friction_rows`);
``joint_dynamics=False`` leaves them out.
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
from ._configuration import unit_configuration
from ._memory import check_log_memory
from ._validation import as_vector, effort_limits, integer, jsonable, per_joint, real_number
from .controllers.base import Controller, _kernels
from .disturbance import ExternalTorque, Friction, MeasurementNoise
from .dynamics import joint_of_dof as _joint_of_dof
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
    """One closed-loop run, recorded on the control grid t_k = k dt, k = 0 .. N−1.

    A run made with ``record_every = r > 1`` holds every r-th instant only, t = 0, r dt,
    2 r dt, ... (``settings["record_every"]``; :attr:`sample_period` is r dt); the
    arrays below then have one row per recorded instant.

    Attributes:
        t: recorded control instants (N,) [s].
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

    @property
    def record_every(self) -> int:
        """r: the run recorded every r-th control instant (1: all of them)."""
        return int(self.settings.get("record_every", 1))

    @property
    def sample_period(self) -> float:
        """The spacing of the recorded instants, r dt [s] (dt unless ``record_every`` > 1)."""
        return self.dt * self.record_every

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
    for rows, method, times in ((slice(0, None, 3), "torque", g * h),
                                (slice(1, None, 3), "torque", g * h + h / 2),
                                (slice(2, None, 3), "torque_left", (g + 1) * h)):
        try:
            values = np.asarray(getattr(disturbance, method)(times, nv))
        except NotImplementedError:
            raise InvalidInputError(f"disturbance {type(disturbance).__name__} must implement "
                                    f"{method}(t, nv) (subclass ExternalTorque and define "
                                    "torque)") from None
        if values.shape != (len(g), nv) or values.dtype.kind not in "iuf":
            raise InvalidInputError(f"disturbance {type(disturbance).__name__}.{method}(t, nv) "
                                    f"must return {len(g)} rows of nv = {nv} real numbers; got "
                                    f"shape {values.shape}, dtype {values.dtype}")
        grid[rows] = values
    if not np.isfinite(grid).all():
        k = int(np.argwhere(~np.isfinite(grid))[0][0])
        t_bad = (first + k // 3) * h + (k % 3) * h / 2
        raise InvalidInputError(f"disturbance {disturbance!r} is not finite at t = {t_bad:g} s: "
                                f"{grid[k].tolist()}")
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


#: The velocity scale v_s [rad/s] of the URDF's Coulomb friction when no Friction gives one.
JOINT_FRICTION_SMOOTHING = Friction().smoothing


def plant_friction_rows(plant: pin.Model, friction: Friction | None,
                        joint_dynamics: bool = True) -> np.ndarray:
    r"""(3, nv): the plant's viscous b, Coulomb F_c and smoothing v_s, all sources summed.

    With ``joint_dynamics`` the URDF's joint dynamics of the plant are added to
    ``friction``'s coefficients, joint by joint:

    .. math::

        b = b_\text{friction} + \text{model.damping}, \qquad
        F_c = F_{c,\text{friction}} + \text{model.friction},

    so τ_f = −b v − F_c tanh(v / v_s), with ``friction``'s smoothing v_s, or
    :data:`JOINT_FRICTION_SMOOTHING` (1e-3 rad/s) without a ``friction``. A run with
    ``joint_dynamics=True`` is therefore the same run as one with ``joint_dynamics=False``
    and ``Friction(viscous=b, coulomb=F_c, smoothing=v_s)``.

    Raises:
        InvalidInputError: as :func:`friction_rows`, or a plant whose damping or friction
            is negative or not finite.
    """
    if not isinstance(joint_dynamics, bool | np.bool_):
        raise InvalidInputError(f"joint_dynamics must be True or False; got {joint_dynamics!r}")
    nv = plant.nv
    rows = friction_rows(friction, nv)
    if not joint_dynamics:
        return rows
    damping, coulomb = joint_dynamics_of(plant)
    if friction is None:
        rows[2] = JOINT_FRICTION_SMOOTHING
    rows[0] += damping
    rows[1] += coulomb
    return rows


def joint_dynamics_of(plant: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """The plant's URDF viscous damping [N m s/rad] and Coulomb friction [N m], per dof.

    Raises:
        InvalidInputError: a negative or non-finite coefficient (a model edited by hand).
    """
    damping = np.array(plant.damping, dtype=float)
    coulomb = np.array(plant.friction, dtype=float)
    for name, values in (("damping", damping), ("friction", coulomb)):
        if values.shape != (plant.nv,) or not (np.isfinite(values).all() and (values >= 0).all()):
            raise InvalidInputError(f"the plant's model.{name} must be {plant.nv} finite values "
                                    f">= 0 (the URDF's joint dynamics); got {values.tolist()}")
    return damping, coulomb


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


def _grid(duration: float, dt: float, substeps: int) -> tuple[int, float, float, int]:
    """The number of control periods and the checked ``dt``, ``duration``, ``substeps``.

    ``dt`` and ``duration`` are real numbers (Python or NumPy, a float32 read as its
    shortest decimal: ``np.float32(1e-3)`` is 1 ms), ``substeps`` an integer (NumPy
    integers accepted; bools and floats refused).
    """
    dt, duration, substeps = _grid_values(duration, dt, substeps)
    steps = round(duration / dt)
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidInputError(f"duration ({duration} s) must be a whole number of control "
                                f"periods dt ({dt} s)")
    return steps, dt, duration, substeps


def _check_grid(duration: float, dt: float, substeps: int) -> int:
    """The number of control periods, after checking the grid's arguments (see :func:`_grid`)."""
    return _grid(duration, dt, substeps)[0]


def _grid_values(duration, dt, substeps) -> tuple[float, float, int]:
    """dt, duration as floats and substeps as an int, each checked (see :func:`_grid`)."""
    dt = _seconds("dt", dt)
    duration = _seconds("duration", duration)
    substeps = integer("", "substeps", substeps, 1)
    return dt, duration, substeps


def _seconds(name: str, value) -> float:
    """A positive, finite number of seconds (Python or NumPy real number) as a float."""
    try:
        seconds = real_number("", name, value, f"{name} > 0", "s")
    except InvalidInputError:
        seconds = math.nan
    if not (math.isfinite(seconds) and seconds > 0):
        raise InvalidInputError(f"{name} must be a positive number of seconds; got {value!r} "
                                f"({type(value).__name__})")
    return seconds


def _check_kinds(reference, disturbance, friction, noise) -> None:
    """Each optional input is None or of its kind (a Reference, an ExternalTorque, ...)."""
    for name, value, kind, methods in (
            ("reference", reference, "a Reference (SinusoidReference, ...)", ("sample",)),
            ("disturbance", disturbance, "an ExternalTorque (StepTorque, ...)",
             ("torque", "torque_left")),
            ("friction", friction, "a Friction", ()),
            ("noise", noise, "a MeasurementNoise", ())):
        if value is None:
            continue
        ok = (all(callable(getattr(value, m, None)) for m in methods) if methods
              else isinstance(value, Friction if name == "friction" else MeasurementNoise))
        if not ok:
            raise InvalidInputError(f"simulate: {name} must be None or {kind}; got "
                                    f"{type(value).__name__}")


def _sampled(reference, plant: pin.Model, t: np.ndarray):
    """``reference.sample(plant, t)``, its shapes and finiteness checked (user references)."""
    try:
        arrays = reference.sample(plant, t)
    except NotImplementedError:
        raise InvalidInputError(f"reference {type(reference).__name__} must implement "
                                "displacement(t, nv) (subclass Reference and define it)") from None
    sizes = (plant.nq, plant.nv, plant.nv)
    if not (isinstance(arrays, tuple | list) and len(arrays) == 3):
        raise InvalidInputError(f"reference {type(reference).__name__}.sample(model, t) must "
                                f"return (q_ref, v_ref, a_ref); got {type(arrays).__name__}")
    checked = []
    for name, values, size in zip(("q_ref", "v_ref", "a_ref"), arrays, sizes, strict=True):
        values = np.asarray(values)
        if values.shape != (len(t), size) or values.dtype.kind not in "iuf":
            raise InvalidInputError(f"reference {type(reference).__name__}: {name} must have "
                                    f"shape ({len(t)}, {size}) of real numbers; got shape "
                                    f"{values.shape}, dtype {values.dtype}")
        if not np.isfinite(values).all():
            k = int(np.argwhere(~np.isfinite(values))[0][0])
            raise NonFiniteInputError(f"reference {type(reference).__name__}: {name} is not "
                                      f"finite at t = {t[k]:g} s: {values[k].tolist()}")
        checked.append(np.ascontiguousarray(values, dtype=np.float64))
    return checked


def _check_velocity_bound(value) -> float:
    """``velocity_bound`` as a float > 0 (inf: no bound) [rad/s]."""
    bound = real_number("simulate", "velocity_bound", value, "velocity_bound > 0 (inf for none)",
                        "rad/s")
    if not bound > 0:  # NaN fails too: every comparison with it is false
        raise InvalidInputError(f"simulate: velocity_bound must be > 0 [rad/s] (inf for no "
                                f"bound); got {bound!r}")
    return bound


#: Control periods per chunk: the reference, the external torque and the noise are sampled
#: this many periods at a time, so that a long run holds only its log in memory.
CHUNK = 8192


def diverged_error(model: pin.Model, k: int, dt: float, message: str, q, v, dof=None,
                   result=None) -> SimulationDivergedError:
    """The error of a run stopped at control instant ``k``.

    It carries the time, the joint of velocity coordinate ``dof`` (if one is to blame),
    the state (q, v) and the partial ``result``.
    """
    name = model.names[_joint_of_dof(model, dof)] if dof is not None else None
    return SimulationDivergedError(
        f"simulation diverged at t = {k * dt:.6g} s"
        f"{'' if name is None else f', joint {name!r}'}:"
        f" {message}; q = {q.tolist()}, v = {v.tolist()}",
        time=k * dt, joint=name, q=q.copy(), v=v.copy(), result=result)


def _simulate_on_mujoco(plant, controller, reference, q0, v0, duration, dt, substeps,
                        disturbance, friction, noise, actuator_limit, velocity_bound, progress,
                        every, joint_dynamics, steps):
    """:func:`simulate` on a MuJoCo plant, after the checks both plants share."""
    from ._mujoco_loop import simulate_mujoco

    if joint_dynamics is not None and bool(joint_dynamics) != plant.damping:
        raise InvalidInputError(
            f"simulate: joint_dynamics={joint_dynamics!r} disagrees with this MuJoCo plant, "
            f"built with damping={plant.damping}: a MuJoCo plant's joint dynamics are "
            f"compiled into it; build MujocoPlant(..., damping={bool(joint_dynamics)})")
    if every != 1:
        raise InvalidInputError("simulate: record_every > 1 is not supported on a MuJoCo "
                                f"plant yet; got {every} (record every instant, or use the "
                                "Pinocchio plant for long thinned runs)")
    _check_kinds(reference, disturbance, friction, noise)
    model = plant.model
    q0 = unit_configuration(model, "simulate", "q0", as_vector("q0", q0, model.nq))
    check_log_memory(steps, steps, 1, model.nq, model.nv, steps, substeps,
                     disturbance is not None, noise is not None)
    return simulate_mujoco(plant, controller, reference, q0, v0, duration, dt,
                           substeps=substeps, disturbance=disturbance, friction=friction,
                           noise=noise, actuator_limit=actuator_limit,
                           velocity_bound=velocity_bound, progress=progress)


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
    record_every: int = 1,
    joint_dynamics: bool | None = None,
) -> Result:
    """Run the closed loop for ``duration`` seconds.

    Args:
        plant: the simulated robot (may differ from ``controller.model``): a Pinocchio
            model, or a :class:`~nftsmc_pin.mujoco_plant.MujocoPlant` (MuJoCo steps it).
        controller: any object with ``compute(q, v, q_ref, v_ref, a_ref) -> tau`` (the
            library's controllers), or None for zero torque (free motion).
        reference: the trajectory to track; None holds q0 with zero velocity.
        q0: initial configuration (size nq); on continuous joints each (cos, sin) pair
            must have norm 1 to within 1e-6 (normalised then), else it is refused.
        v0: initial velocity (size nv).
        duration: simulated time [s], a whole number of control periods.
        dt: control period [s] (zero-order hold); Python or NumPy real number.
        substeps: RK4 steps per control period (the integrator step is dt / substeps);
            an integer >= 1 (Python or NumPy).
        disturbance: external torque τ_ext(t) added to the plant's input.
        friction: joint friction of the plant, unknown to the controller (added to the
            URDF's, see ``joint_dynamics``).
        noise: measurement noise on the state the controller sees.
        actuator_limit: None, ``"urdf"`` (the plant's effort limits, 0 meaning unlimited)
            or limits [N m]; the applied torque is clipped to ±limit.
        velocity_bound: a run whose joint speed exceeds this (> 0, ``inf`` for no bound)
            [rad/s] is stopped as diverged.
        progress: called as ``progress(k, N)`` about every 1 % of the run.
        record_every: record every r-th control instant only (t = 0, r dt, 2 r dt, ...),
            an integer >= 1: for long runs, whose full log would not fit in memory. The
            loop itself is unchanged (the controller still acts every dt); only the
            Result is thinner, and :func:`~nftsmc_pin.metrics.metrics` then sums over
            the recorded instants with the spacing r dt (see its docstring).
        joint_dynamics: apply the viscous damping and Coulomb friction the plant's URDF
            declares (``model.damping``, ``model.friction``) on top of ``friction``, as
            :func:`plant_friction_rows` combines them; False simulates the rigid bodies
            alone (the controllers never know of either). None (the default) means True
            on a Pinocchio model and, on a MuJoCo plant, the plant's own ``damping``
            option (an explicit value must then agree with it).

    Returns:
        The recorded :class:`Result`.

    Raises:
        InvalidInputError: bad arguments (sizes, grid, limits, a configuration that is
            not normalised).
        InsufficientMemoryError: the log (and the result built from it) would not fit in
            the available memory; the message gives the size and a ``record_every`` that
            fits. Checked before the run starts.
        SimulationDivergedError: the state left the finite range or the velocity bound, or
            the controller overflowed; it carries the time, the joint, the state and the
            partial result.
    """
    steps, dt, duration, substeps = _grid(duration, dt, substeps)
    velocity_bound = _check_velocity_bound(velocity_bound)
    every = integer("simulate", "record_every", record_every, 1)
    if progress is not None and not callable(progress):
        raise InvalidInputError(f"simulate: progress must be None or a callable "
                                f"progress(k, N); got {type(progress).__name__}")
    if (controller is not None and not isinstance(controller, Controller)
            and not callable(getattr(controller, "compute", None))):
        raise InvalidInputError(f"simulate: controller must be None or have a method "
                                f"compute(q, v, q_ref, v_ref, a_ref); got "
                                f"{type(controller).__name__}")
    if not isinstance(plant, pin.Model):  # a MuJoCo plant? (mujoco is an optional extra)
        from .mujoco_plant import MujocoPlant

        if isinstance(plant, MujocoPlant):
            return _simulate_on_mujoco(plant, controller, reference, q0, v0, duration, dt,
                                       substeps, disturbance, friction, noise, actuator_limit,
                                       velocity_bound, progress, every, joint_dynamics,
                                       steps)
    if joint_dynamics is None:
        joint_dynamics = True
    if not isinstance(plant, pin.Model):
        raise InvalidInputError(f"simulate: plant must be a pinocchio.Model; got "
                                f"{type(plant).__name__}")
    _check_kinds(reference, disturbance, friction, noise)
    nq, nv = plant.nq, plant.nv
    warn_if_undersampled(controller, dt)
    if controller is None:
        controller = _PassiveController(nv)
    elif not isinstance(controller, Controller):  # its compute was checked above
        controller = _CheckedController(controller, nv)
    check_models(plant, getattr(controller, "inner", controller))
    q = unit_configuration(plant, "simulate", "q0", as_vector("q0", q0, nq)).copy()
    q_start = q.copy()
    v_start = as_vector("v0", v0, nv).copy()
    n_rec = (steps + every - 1) // every  # the instants k = 0, r, 2 r, ... < N
    chunk = min(steps, CHUNK)
    check_log_memory(n_rec, steps, every, nq, nv, chunk, substeps, disturbance is not None,
                     noise is not None)
    t_rec = np.arange(0, steps, every) * dt
    h = dt / substeps
    stride = 1 if disturbance is not None else 0
    ext = np.zeros((1, nv))
    work = np.zeros((integrator.WORK_ROWS, nv))
    rows = plant_friction_rows(plant, friction, joint_dynamics)
    work[integrator.VISCOUS], work[integrator.COULOMB], work[integrator.SMOOTHING] = rows
    draw_noise = noise.sampler(nv) if noise is not None else None
    limit = effort_limits("simulate", "actuator_limit", plant, actuator_limit)
    floor = None if limit is None else -limit
    vector_space = nq == nv

    log = np.zeros((n_rec, nq + 3 * nv))  # q | v | tau | s per recorded row
    q_ref_rec, v_ref_rec = np.zeros((n_rec, nq)), np.zeros((n_rec, nv))
    s_row = (controller._out[_kernels().S] if isinstance(controller, Controller)
             else np.zeros(nv))
    data = plant.createData()
    vs, dq, taus = (work[r] for r in (integrator.VS, integrator.DQ, integrator.TAUS))
    # The state: on vector-space models q is a row of the work array the kernels update.
    v = work[integrator.V]
    v[:] = v_start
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

    def recorded(n):
        """How many of the first n control instants were recorded."""
        return (n + every - 1) // every

    def diverged(k, message, joint=None):
        partial = _result(plant, log, t_rec, q_ref_rec, v_ref_rec, recorded(k), q, v,
                          _settings())
        return diverged_error(plant, k, dt, message, q, v, joint, partial)

    def _settings():
        return jsonable({
            "controller": getattr(controller, "name", type(controller).__name__),
            "gains": getattr(controller, "gains", {}),
            "dt": dt, "substeps": substeps, "duration": duration, "steps": steps,
            "record_every": every,
            "plant": plant.name, "nq": nq, "nv": nv,
            "disturbance": repr(disturbance), "friction": repr(friction), "noise": repr(noise),
            "joint_dynamics": bool(joint_dynamics),
            "actuator_limit": limit,
            "q0": q_start, "v0": v_start,
        })

    substep_range = range(substeps)
    for first in range(0, steps, chunk):
        stop = min(steps, first + chunk)
        t = np.arange(first, stop) * dt
        if reference is None:
            n = stop - first
            q_ref, v_ref, a_ref = np.tile(q_start, (n, 1)), np.zeros((n, nv)), np.zeros((n, nv))
        else:
            q_ref, v_ref, a_ref = _sampled(reference, plant, t)
        if disturbance is not None:
            ext = disturbance_grid(disturbance, first * substeps, stop * substeps, h, nv)
        if draw_noise is None:
            noise_q = None
        else:
            noise_q, noise_v = draw_noise(stop - first)
        if every == 1:
            log_rows = range(first, stop)
            q_ref_rec[first:stop], v_ref_rec[first:stop] = q_ref, v_ref
        else:
            offsets = np.arange(-first % every, stop - first, every)
            log_rows = [-1] * (stop - first)
            for offset in offsets.tolist():
                log_rows[offset] = (first + offset) // every
            q_ref_rec[recorded(first):recorded(stop)] = q_ref[offsets]
            v_ref_rec[recorded(first):recorded(stop)] = v_ref[offsets]
        for i, (log_row, q_ref_k, v_ref_k, a_ref_k) in enumerate(
                zip(log_rows, q_ref, v_ref, a_ref, strict=True)):
            if noise_q is None:
                q_meas, v_meas = q, v
            else:
                q_meas = q + noise_q[i] if vector_space else integrate(plant, q, noise_q[i])
                v_meas = v + noise_v[i]
            try:
                tau = compute(q_meas, v_meas, q_ref_k, v_ref_k, a_ref_k)
            except NumericalError as exc:
                raise diverged(first + i, f"the controller failed: {exc}") from exc
            if limit is not None:  # a new array: tau may be the controller's own
                tau = np.maximum(np.minimum(tau, limit), floor)
            for sub in substep_range:
                row = 3 * (i * substeps + sub) * stride
                begin(work, q, tau, s_row, log, log_row if sub == 0 else -1, ext, row,
                      vector_space)
                acc = aba(plant, data, qs if vector_space else q, vs, taus, world)
                stage(0, h, work, acc, ext, row + stride, vector_space)
                acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs,
                          taus, world)
                stage(1, h, work, acc, ext, row + stride, vector_space)
                acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs,
                          taus, world)
                stage(2, h, work, acc, ext, row + 2 * stride, vector_space)
                acc = aba(plant, data, qs if vector_space else integrate(plant, q, dq), vs,
                          taus, world)
                bad = finish(h, work, acc, vector_space, velocity_bound)
                if not vector_space:
                    q = integrate(plant, q, dq)
                if bad >= 0:
                    raise diverged(first + i + 1, "state not finite or beyond the velocity "
                                   f"bound ({velocity_bound:g} rad/s)", joint=bad)
            if progress is not None and (first + i) % report_every == 0:
                progress(first + i, steps)
    if progress is not None:
        progress(steps, steps)
    return _result(plant, log, t_rec, q_ref_rec, v_ref_rec, n_rec, q, v, _settings(),
                   controller, counters)


def _result(plant, log, t, q_ref, v_ref, n, q, v, settings, controller=None,
            counters=None) -> Result:
    """Assemble a Result from the first ``n`` logged rows."""
    nq, nv = plant.nq, plant.nv
    columns = np.split(log[:n], [nq, nq + nv, nq + 2 * nv], axis=1)
    q_log, v_log, tau_log, s_log = (np.ascontiguousarray(c) for c in columns)
    if plant.nq == plant.nv:
        with np.errstate(over="ignore"):  # a diverged run's last rows may be near 1e308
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


