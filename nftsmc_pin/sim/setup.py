"""The run core: one closed-loop run's arguments, checked once, and all a loop needs.

Every loop (our RK4 loop, :mod:`.batched`, the MuJoCo loop, and any later one) builds a
:class:`RunSetup` per run and takes everything from it:

* the checked grid (dt, duration, substeps, ``record_every``), initial state, velocity
  bound, actuator limits and progress callback;
* the RK4 steps per control period that keep the plant's damping stable
  (:mod:`.stability`): chosen when ``substeps`` is None, a warning when a given number is
  below them, the likely cause and its fixes in a divergence's message;
* the URDF's position and velocity limits (:mod:`.limits`): a reference, q0 or v0 outside
  them is refused before the run unless ``allow_outside_limits=True``;
* the controller to call: a library controller as it is, a law of your own wrapped so
  that each torque is checked, or zero torque;
* the plant's friction as one law (:func:`~.forces.plant_friction_rows`): the run's
  :class:`~nftsmc_pin.sim.disturbance.Friction` and the URDF's joint dynamics, with one
  smoothing;
* the references (:meth:`RunSetup.references`), the external torque at the RK4 stages
  (:meth:`RunSetup.external`) and the measurement noise (:meth:`RunSetup.noise`), each a
  chunk of control periods at a time, checked;
* the memory check, the log (:class:`Recording`), the settings every engine writes alike,
  the divergence error with its partial result, and the :class:`~.result.Result`.

A plant is a ``pinocchio.Model`` (our RK4 loop steps it) or an *engine plant*, such as
:class:`~nftsmc_pin.mujoco.plant.MujocoPlant`: an object with a Pinocchio ``model`` of the
robot, ``joint_dynamics(requested)`` and ``run(setup)`` (docs/architecture.md, "add a
plant").
"""

from __future__ import annotations

import contextlib
import threading
import warnings
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..checks import (
    as_vector,
    effort_limits,
    flag,
    integer,
    jsonable,
    positive_number,
    real_number,
)
from ..controllers.base import Controller
from ..exceptions import (
    DiscretizationWarning,
    InvalidInputError,
    NftsmcError,
    NonFiniteInputError,
    NumericalError,
    RunFailedError,
    SimulationDivergedError,
)
from ..model.configuration import unit_configuration
from ..model.dynamics import joint_labels, joint_of_dof
from .disturbance import Friction, MeasurementNoise
from .forces import combined_friction_rows, disturbance_grid, friction_rows, joint_dynamics_of
from .implicit_friction import (
    IMPLICIT,
    RK4,
    ImplicitFrictionStep,
    friction_rate,
    implicit_friction_step,
)
from .limits import JointLimits
from .memory import check_log_memory
from .result import Result
from .stability import AUTO_TARGET, MAX_SUBSTEPS, RK4_REAL_LIMIT, Stiffness, plant_stiffness

#: Control periods per chunk: the reference, the external torque and the noise are sampled
#: this many periods at a time, so that a long run holds only its log in memory.
CHUNK = 8192

_COUNTERS = ("calls", "guard_hits")


class PassiveController:
    """Zero torque: free motion of the plant (``controller=None``)."""

    name = "passive"

    def __init__(self, nv: int):
        self._zero = np.zeros(nv)

    def compute(self, q, v, q_ref, v_ref, a_ref):
        """Zero torque [N m]."""
        return self._zero


class CheckedController:
    """A law of your own, each of its torques checked for size and finiteness.

    An error the law raises that is not the library's becomes a
    :class:`~nftsmc_pin.exceptions.RunFailedError` naming the law, its own error chained
    (the command line then says it in one line).
    """

    def __init__(self, controller, nv: int):
        self.inner, self.nv = controller, nv
        self.name = getattr(controller, "name", type(controller).__name__)
        self.gains = getattr(controller, "gains", {})

    def compute(self, q, v, q_ref, v_ref, a_ref):
        """The law's torque, checked: nv finite real numbers."""
        try:
            tau = self.inner.compute(q, v, q_ref, v_ref, a_ref)
        except NftsmcError:
            raise
        except Exception as exc:
            raise RunFailedError(f"{self.name}.compute(q, v, q_ref, v_ref, a_ref) raised "
                                 f"{type(exc).__name__}: {exc}") from exc
        try:
            return as_vector("the controller's torque tau", tau, self.nv)
        except NonFiniteInputError as exc:
            raise NumericalError(str(exc)) from exc


# -- checks -------------------------------------------------------------------------------

def check_grid(duration, dt, substeps) -> tuple[int, float, float, int | None]:
    """The number of control periods N and the checked ``dt``, ``duration``, ``substeps``.

    ``dt`` and ``duration`` are positive finite numbers [s] (a float32 read as its
    shortest decimal: ``np.float32(1e-3)`` is 1 ms), ``duration`` a whole number of
    periods; ``substeps`` None (automatic) or an integer >= 1 (NumPy integers accepted;
    bools and floats refused).

    Raises:
        InvalidInputError: naming the argument.
    """
    dt = positive_number("", "dt", dt, "s")
    duration = positive_number("", "duration", duration, "s")
    substeps = None if substeps is None else integer("", "substeps", substeps, 1)
    if substeps is not None and substeps > MAX_SUBSTEPS:
        raise InvalidInputError(
            f"substeps must be at most {MAX_SUBSTEPS} RK4 steps per control period (h = dt / "
            f"{MAX_SUBSTEPS} = {dt / MAX_SUBSTEPS:.3g} s is stable for damping rates up to "
            f"{RK4_REAL_LIMIT * MAX_SUBSTEPS / dt:.2g} 1/s); got {substeps}, a run that would "
            "not end: leave substeps unset (automatic, --substeps omitted)")
    steps = round(duration / dt)
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidInputError(f"duration ({duration} s) must be a whole number of control "
                                f"periods dt ({dt} s)")
    return steps, dt, duration, substeps


def check_velocity_bound(value) -> float:
    """``velocity_bound`` as a float > 0 (inf: no bound) [rad/s]."""
    bound = real_number("simulate", "velocity_bound", value, "velocity_bound > 0 (inf for none)",
                        "rad/s")
    if not bound > 0:  # NaN fails too: every comparison with it is false
        raise InvalidInputError(f"simulate: velocity_bound must be > 0 [rad/s] (inf for no "
                                f"bound); got {bound!r}")
    return bound


def check_kinds(reference, disturbance, friction, noise) -> None:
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


def check_models(plant: pin.Model, controller) -> None:
    """Refuse a controller whose model (if it has one) is not the plant's size."""
    model = getattr(controller, "model", None)
    if isinstance(model, pin.Model) and (model.nq, model.nv) != (plant.nq, plant.nv):
        raise InvalidInputError(f"the controller's model (nq = {model.nq}, nv = {model.nv}) "
                                f"does not match the plant (nq = {plant.nq}, nv = {plant.nv})")


def check_controller(controller) -> None:
    """A controller is None or has a ``compute(q, v, q_ref, v_ref, a_ref)`` method."""
    if (controller is not None and not isinstance(controller, Controller)
            and not callable(getattr(controller, "compute", None))):
        raise InvalidInputError(f"simulate: controller must be None or have a method "
                                f"compute(q, v, q_ref, v_ref, a_ref); got "
                                f"{type(controller).__name__}")


def warn_if_undersampled(controller, dt: float, stacklevel: int = 2) -> None:
    """Warn (:class:`DiscretizationWarning`) when ``controller`` is unstable sampled at dt.

    ``stacklevel`` as :func:`warnings.warn`'s, counted from the caller of this function.
    """
    ratio = getattr(controller, "sampling_ratio", None)
    if ratio is not None and ratio(dt) >= 2.0:
        warnings.warn(
            f"{controller.name}: dt K/phi = {ratio(dt):.3g} >= 2 at dt = {dt:g} s: its boundary "
            "layer is unstable when sampled this slowly, and its torque will chatter (switch "
            f"sign every period); dt < {2 * dt / ratio(dt):.3g} s keeps it stable",
            DiscretizationWarning, stacklevel=stacklevel + 1)


def sample_reference(reference, plant: pin.Model, t: np.ndarray):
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


def diverged_error(model: pin.Model, k: int, dt: float, message: str, q, v, dof=None,
                   result=None, hint: str = "") -> SimulationDivergedError:
    """The error of a run stopped at control instant ``k``.

    It carries the time, the joint of velocity coordinate ``dof`` (if one is to blame),
    the state (q, v) and the partial ``result``; ``hint`` (the likely cause and its fixes,
    :func:`divergence_hint`) goes before the state.
    """
    name = model.names[joint_of_dof(model, dof)] if dof is not None else None
    return SimulationDivergedError(
        f"simulation diverged at t = {k * dt:.6g} s"
        f"{'' if name is None else f', joint {name!r}'}:"
        f" {message}{hint}; q = {q.tolist()}, v = {v.tolist()}",
        time=k * dt, joint=name, q=q.copy(), v=v.copy(), result=result)


def choose_substeps(stiffness: Stiffness, dt: float, given: int | None, warn: bool = True,
                    stacklevel: int = 2, implicit_at=None) -> tuple[int, str]:
    """RK4 steps per control period and why: ``(n, "automatic")`` or ``(given, "given")``.

    None chooses :meth:`~.stability.Stiffness.substeps` (h λ_max <= 2), with one
    :class:`DiscretizationWarning` line when it subdivides; a given number is honoured,
    with one warning line when it is below the stable count
    (:meth:`~.stability.Stiffness.minimum`, h λ_max < 2.785). ``warn=False``: the caller
    warns (a batch, once). ``stacklevel`` as :func:`warnings.warn`'s, from the caller.
    ``implicit_at(n)``: whether the plant takes the joint friction implicitly at n steps
    per period (:mod:`.implicit_friction`; None: never): said, and no given count is then
    too few for its stability.
    """
    if given is None:
        count = stiffness.substeps(dt)
        implicit = implicit_at is not None and implicit_at(count)
        if count > MAX_SUBSTEPS:
            raise InvalidInputError(
                f"simulate: the plant's damping needs {count} RK4 steps per control period "
                f"({stiffness.cause()}), more than the {MAX_SUBSTEPS} a run may take: "
                "shorten dt, or pass joint_dynamics=False (for the plant and the controller)")
        if count > 1 and warn:
            kind = ("semi-implicit Euler step, the joint friction implicit (its Coulomb part "
                    "is beyond RK4),") if implicit else "RK4 step"
            warnings.warn(
                f"simulate: the plant's {kind} is dt/{count} = {dt / count:.3g} s "
                f"({count} substeps per control period) for the {stiffness.cause()}; "
                "substeps=N sets another count, joint_dynamics=False (for the plant and the "
                "controller) drops the URDF's damping",
                DiscretizationWarning, stacklevel=stacklevel + 1)
        return count, "automatic"
    needed = stiffness.minimum(dt)
    if warn and given < needed and not (implicit_at is not None and implicit_at(given)):
        warnings.warn(
            f"simulate: substeps = {given} (h = {dt / given:.3g} s) is below the {needed} RK4 "
            f"steps per control period that keep the plant stable ({stiffness.cause()}): the "
            f"run will likely diverge; leave substeps unset (automatic: "
            f"{stiffness.substeps(dt)}) or pass joint_dynamics=False",
            DiscretizationWarning, stacklevel=stacklevel + 1)
    return given, "given"


def divergence_hint(stiffness: Stiffness, dt: float, substeps: int,
                    without_damping: str = "joint_dynamics=False for the plant and the "
                                           "controller") -> str:
    """The likely cause of a divergence and its two fixes, when the damping is stiff for h.

    Empty unless the step h = dt / substeps has h λ_max above the automatic choice's 2.
    ``without_damping``: how to run this plant without its damping (an engine plant's
    ``without_damping``, e.g. MuJoCo's).
    """
    h = dt / substeps
    if not h * stiffness.rate > AUTO_TARGET:
        return ""
    count = stiffness.substeps(dt)
    return (f"; likely cause: {stiffness.cause()}, and this run's step is h = {h:.3g} s; "
            f"fixes: substeps={count} (--substeps {count}), or {without_damping}")


# -- one controller, one run at a time -----------------------------------------------------

_RUNNING: dict[int, int] = {}  # id of a library controller in a run -> the thread running it
_RUNNING_LOCK = threading.Lock()


@contextlib.contextmanager
def claimed(controller, dt: float | None = None):
    """Hold ``controller`` for one run; refuse it if a run in another thread holds it.

    A library controller keeps per-call state (its last call's rows, Pinocchio's
    workspace): two runs sharing one would silently compute with each other's. A law of
    your own is yours to make safe, and is not held. Once held, a library controller
    learns the run's control period ``dt`` [s] when given
    (:meth:`~nftsmc_pin.controllers.base.Controller.use_period`: computed torque's hold).

    Raises:
        InvalidInputError: the controller is already running, saying what to do instead.
    """
    if not isinstance(controller, Controller):
        yield
        return
    key, thread = id(controller), threading.get_ident()
    with _RUNNING_LOCK:
        holder = _RUNNING.get(key)
        if holder is not None:
            where = "this thread" if holder == thread else "another thread"
            raise InvalidInputError(
                f"{controller.name}: this controller is already running a simulation in "
                f"{where}; a controller keeps per-call state, so give each run its own "
                "(copy.copy(controller) makes an independent one)")
        _RUNNING[key] = thread
    try:
        if dt is not None:
            controller.use_period(dt)
        yield
    finally:
        with _RUNNING_LOCK:
            _RUNNING.pop(key, None)


# -- the log ----------------------------------------------------------------------------------

class Recording:
    """The log of one run: rows q | v | τ | s per recorded instant, and the references.

    Args:
        log: (n_rec, nq + 3 nv) rows (a view into a batch's log is fine).
        q_ref, v_ref: (n_rec, nq), (n_rec, nv): the references at the recorded instants.
        every: r, the run records the instants k = 0, r, 2 r, ...
    """

    def __init__(self, log: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray, every: int):
        self.log, self.q_ref, self.v_ref, self.every = log, q_ref, v_ref, every

    def recorded(self, n: int) -> int:
        """How many of the first n control instants are recorded."""
        return (n + self.every - 1) // self.every

    def begin_chunk(self, first: int, stop: int, q_ref: np.ndarray, v_ref: np.ndarray):
        """Record the chunk's references; its log row per instant (-1: not recorded)."""
        every = self.every
        if every == 1:
            self.q_ref[first:stop], self.v_ref[first:stop] = q_ref, v_ref
            return range(first, stop)
        offsets = np.arange(-first % every, stop - first, every)
        rows = [-1] * (stop - first)
        for offset in offsets.tolist():
            rows[offset] = (first + offset) // every
        self.q_ref[self.recorded(first):self.recorded(stop)] = q_ref[offsets]
        self.v_ref[self.recorded(first):self.recorded(stop)] = v_ref[offsets]
        return rows


# -- the setup --------------------------------------------------------------------------------

class RunSetup:
    """Everything one closed-loop run needs, its arguments checked (see the module docstring).

    The arguments are :func:`~nftsmc_pin.sim.loop.simulate`'s, and ``chunk`` (control
    periods sampled at a time, :data:`CHUNK` by default), ``warn_sampling`` (False: the
    caller warns once for a batch of runs, of the sampling and of the substeps) and
    ``check_reference`` (False: the caller checked this reference against the limits
    already, a batch's runs sharing it). One setup serves one run: its noise streams
    advance as the run draws them.

    Attributes:
        plant: the plant as given; ``engine`` is None for a ``pinocchio.Model``.
        model: its Pinocchio model (the plant itself, or an engine plant's ``model``).
        law: the controller as given; ``controller`` what the loop calls.
        steps, dt, duration, substeps, every: the grid (``every``: ``record_every``).
        substeps_reason: ``"automatic"`` or ``"given"`` (or an engine's own, e.g. the
            MuJoCo plant's fixed timestep).
        stiffness: the plant's stiffest damped mode (:class:`~.stability.Stiffness`).
        q0, v0: the checked initial state.
        limit, floor: the actuators' ±limit [N m] (None: unlimited).
        joint_dynamics: whether the URDF's joint dynamics act.
        friction_rows: (3, nv) b, F_c, v_s of all the plant's friction, one law.
        loop_friction_rows: the part the loop applies itself (an engine may apply the
            viscous joint damping in its own joints).
        extra_settings: what an engine adds to the Result's settings.
    """

    def __init__(self, plant, controller, reference, q0, v0, duration, dt, *, substeps=None,
                 disturbance=None, friction=None, noise=None, actuator_limit=None,
                 velocity_bound=1e4, progress: Callable[[int, int], None] | None = None,
                 record_every=1, joint_dynamics: bool | None = None,
                 allow_outside_limits: bool = False, chunk: int | None = None,
                 warn_sampling: bool = True, check_reference: bool = True):
        self._check_arguments(controller, progress, joint_dynamics, allow_outside_limits)
        self.steps, self.dt, self.duration, given = check_grid(duration, dt, substeps)
        self.velocity_bound = check_velocity_bound(velocity_bound)
        self.every = integer("simulate", "record_every", record_every, 1)
        if self.every > self.steps:
            raise InvalidInputError(
                f"simulate: record_every must be at most the run's {self.steps} control "
                f"periods (duration / dt); got {self.every}, which would record t = 0 alone")
        self.progress, self.report_every = progress, max(1, self.steps // 100)
        self.plant, self.model, self.engine = self._plant(plant)
        check_kinds(reference, disturbance, friction, noise)
        self.reference, self.disturbance, self.friction, self.noise = (reference, disturbance,
                                                                       friction, noise)
        self.nq, self.nv = self.model.nq, self.model.nv
        self.vector_space = self.nq == self.nv
        self._controller(controller, warn_sampling)
        self.q0 = unit_configuration(self.model, "simulate", "q0",
                                     as_vector("q0", q0, self.nq)).copy()
        self.v0 = as_vector("v0", v0, self.nv).copy()
        self.n_rec = (self.steps + self.every - 1) // self.every
        self.chunk = min(self.steps, CHUNK if chunk is None else chunk)
        self._friction(joint_dynamics)
        self.stiffness = plant_stiffness(self.model, self._explicit_damping())
        self._friction_h, self._friction_step = None, None  # friction_step's, per step h
        self.substeps, self.substeps_reason = choose_substeps(self.stiffness, self.dt, given,
                                                              warn_sampling, stacklevel=3,
                                                              implicit_at=self.implicit_at)
        self._draw_noise = noise.sampler(self.nv) if noise is not None else None
        self.limit = effort_limits("simulate", "actuator_limit", self.model, actuator_limit)
        self.floor = None if self.limit is None else -self.limit
        self.extra_settings: dict = {}
        self.allow_outside_limits = bool(allow_outside_limits)
        if not self.allow_outside_limits:
            self._check_limits(check_reference)

    # -- construction ---------------------------------------------------------------------
    @staticmethod
    def _check_arguments(controller, progress, joint_dynamics, allow_outside_limits) -> None:
        if progress is not None and not callable(progress):
            raise InvalidInputError(f"simulate: progress must be None or a callable "
                                    f"progress(k, N); got {type(progress).__name__}")
        check_controller(controller)
        if joint_dynamics is not None:
            flag("", "joint_dynamics", joint_dynamics)
        flag("", "allow_outside_limits", allow_outside_limits)

    @staticmethod
    def _plant(plant):
        """(plant, its Pinocchio model, its engine name or None for our RK4)."""
        if isinstance(plant, pin.Model):
            return plant, plant, None
        model = getattr(plant, "model", None)
        if isinstance(model, pin.Model) and callable(getattr(plant, "run", None)):
            return plant, model, getattr(plant, "engine", type(plant).__name__)
        raise InvalidInputError(f"simulate: plant must be a pinocchio.Model or an engine "
                                f"plant such as MujocoPlant; got {type(plant).__name__}")

    def _controller(self, controller, warn_sampling: bool) -> None:
        self.law = controller
        if warn_sampling:  # at the line that called simulate (RunSetup, then simulate)
            warn_if_undersampled(controller, self.dt, stacklevel=4)
        if controller is None:
            self.controller = PassiveController(self.nv)
        elif isinstance(controller, Controller):
            self.controller = controller
        else:  # its compute was checked in _check_arguments
            self.controller = CheckedController(controller, self.nv)
        check_models(self.model, controller)
        self.counters = {name: int(getattr(controller, name)) for name in _COUNTERS
                         if hasattr(controller, name)}

    def _friction(self, requested: bool | None) -> None:
        """One friction law of the run's friction and the plant's joint dynamics."""
        if self.engine is None:
            on, native = (True if requested is None else bool(requested)), False
            damping, coulomb = joint_dynamics_of(self.model) if on else (None, None)
        else:
            on, damping, coulomb, native = self.plant.joint_dynamics(requested)
        self.joint_dynamics = bool(on)
        if not on:
            self.friction_rows = friction_rows(self.friction, self.nv)
            self.loop_friction_rows = self.friction_rows
            return
        self.friction_rows = combined_friction_rows(self.friction, self.nv, damping, coulomb)
        self.loop_friction_rows = (combined_friction_rows(self.friction, self.nv,
                                                          np.zeros(self.nv), coulomb)
                                   if native else self.friction_rows)

    def _explicit_damping(self) -> np.ndarray:
        """The viscous b [per dof] the plant integrates explicitly (what limits its step).

        All of it on our RK4; on an engine plant that damps implicitly
        (``implicit_damping``, e.g. MuJoCo's Euler and implicit integrators) only the part
        the loop applies itself.
        """
        if self.engine is not None and getattr(self.plant, "implicit_damping", False):
            return self.loop_friction_rows[0]
        return self.friction_rows[0]

    def _check_limits(self, check_reference: bool) -> None:
        """Refuse a reference (on the control grid), q0 or v0 outside the URDF's limits."""
        limits = JointLimits.of(self.model)
        if self.reference is not None and check_reference:
            for first, stop in self.chunks():
                q_ref, v_ref, _ = self.references(first, stop)
                t = np.arange(first, stop) * self.dt
                limits.check_positions("the reference q_ref", q_ref, t)
                limits.check_speeds("the reference's velocity v_ref", v_ref, t)
        limits.check_positions("the initial configuration q0", self.q0[None, :])
        limits.check_speeds("the initial velocity v0", self.v0[None, :])

    def use_substeps(self, substeps: int, reason: str) -> None:
        """Let an engine step ``substeps`` times per period for its own ``reason``.

        (The MuJoCo plant with a fixed ``timestep``.) Warns, as a given count, when it is
        below the stable count.
        """
        self.substeps = choose_substeps(self.stiffness, self.dt, substeps, stacklevel=5)[0]
        self.substeps_reason = reason

    def friction_step(self) -> ImplicitFrictionStep | None:
        """The step our loop takes instead of RK4 (:mod:`.implicit_friction`), or None.

        None when RK4 resolves the Coulomb friction the loop applies (or an engine plant
        runs the loop).
        """
        return self._step_for(self.dt / self.substeps)

    def implicit_at(self, substeps: int) -> bool:
        """Whether ``substeps`` steps per period take the implicit-friction step.

        That step is stable at any count: no count is then too few for the damping.
        """
        return self._step_for(self.dt / substeps) is not None

    def _step_for(self, h: float) -> ImplicitFrictionStep | None:
        if self.engine is not None:
            return None
        if self._friction_h != h:  # one step kept: the run's own h
            self._friction_h = h
            self._friction_step = implicit_friction_step(self.model, self.loop_friction_rows, h,
                                                         self.velocity_bound)
        return self._friction_step

    def engine_friction_substeps(self) -> int:
        """The steps per period an engine plant's explicit step needs for its Coulomb friction.

        The fewest n with (dt / n) λ ≤ 2 (:meth:`~.stability.Stiffness.substeps`), λ the stiffest
        mode of M⁻¹ diag(b + F_c / v_s) near v = 0 (:func:`~.implicit_friction.friction_rate`;
        b the damping the engine integrates explicitly, F_c and v_s the Coulomb friction the
        loop applies); 1 without Coulomb friction. Our plant has no such need: where RK4 cannot
        resolve the friction it takes it implicitly.
        """
        rows = np.array(self.loop_friction_rows, dtype=float)
        rows[0] = self._explicit_damping()
        return Stiffness(friction_rate(self.model, rows)).substeps(self.dt)

    def loop_rows(self) -> np.ndarray:
        """(3, nv) friction rows the RK4 kernels apply: none where the friction is implicit."""
        rows = np.array(self.loop_friction_rows, dtype=float)
        if self.friction_step() is not None:
            rows[:2] = 0.0
        return rows

    # -- what a loop asks for, chunk by chunk ---------------------------------------------
    def check_memory(self, runs: int = 1) -> None:
        """Refuse (InsufficientMemoryError) ``runs`` such runs that would not fit in memory."""
        check_log_memory(self.n_rec, self.steps, self.every, self.nq, self.nv, self.chunk,
                         self.substeps, self.disturbance is not None, self.noise is not None,
                         runs=runs)

    def chunks(self, size: int | None = None):
        """(first, stop) control instants of each chunk of the run."""
        size = self.chunk if size is None else size
        return ((first, min(self.steps, first + size)) for first in range(0, self.steps, size))

    def references(self, first: int, stop: int):
        """q_ref, v_ref, a_ref at the control instants first .. stop - 1, checked.

        Without a reference, q0 held with zero velocity.
        """
        if self.reference is None:
            n = stop - first
            return (np.tile(self.q0, (n, 1)), np.zeros((n, self.nv)), np.zeros((n, self.nv)))
        return sample_reference(self.reference, self.model, np.arange(first, stop) * self.dt)

    def external(self, first: int, stop: int, h: float):
        """τ_ext at the RK4 stage times of integrator steps first .. stop - 1 of length h.

        Three rows per step (see :func:`~.forces.disturbance_grid`); None without a
        disturbance.
        """
        if self.disturbance is None:
            return None
        return disturbance_grid(self.disturbance, first, stop, h, self.nv)

    def noise_draw(self, count: int):
        """The next ``count`` noise samples (n_q, n_v), each (count, nv); (None, None) without."""
        if self._draw_noise is None:
            return None, None
        return self._draw_noise(count)

    def recording(self) -> Recording:
        """A new, empty log of this run."""
        return Recording(np.zeros((self.n_rec, self.nq + 3 * self.nv)),
                         np.zeros((self.n_rec, self.nq)), np.zeros((self.n_rec, self.nv)),
                         self.every)

    def sliding_row(self) -> np.ndarray:
        """The row the loop logs as s: the library controller's live view of it, else zeros."""
        controller = self.controller
        if isinstance(controller, Controller):
            return controller.sliding_view()
        return np.zeros(self.nv)

    # -- what a run ends with -------------------------------------------------------------
    def finished(self, recording: Recording, q, v) -> Result:
        """The Result of the whole run, after its last progress report (N of N)."""
        if self.progress is not None:
            self.progress(self.steps, self.steps)
        return self.result(recording, self.n_rec, q, v)

    def settings(self) -> dict:
        """What produced the run, the same keys on every engine (JSON-able)."""
        controller = self.controller
        return jsonable({
            "controller": getattr(controller, "name", type(controller).__name__),
            "gains": getattr(controller, "gains", {}),
            "gains_source": getattr(controller, "gains_source", "given"),
            "hold_period": getattr(controller, "hold_period", None),
            "dt": self.dt, "substeps": self.substeps, "substeps_reason": self.substeps_reason,
            "damping_rate": self.stiffness.rate,
            "plant_step": (None if self.engine is not None else  # the engine's own
                           RK4 if self.friction_step() is None else IMPLICIT),
            "duration": self.duration,
            "steps": self.steps, "record_every": self.every,
            "plant": self.model.name, "nq": self.nq, "nv": self.nv,
            "plant_engine": self.engine or "pinocchio",
            "disturbance": repr(self.disturbance), "friction": repr(self.friction),
            "noise": repr(self.noise), "joint_dynamics": self.joint_dynamics,
            "actuator_limit": self.limit, "allow_outside_limits": self.allow_outside_limits,
            "q0": self.q0, "v0": self.v0,
            **joint_labels(self.model), **self.extra_settings,
        })

    def result(self, recording: Recording, n: int, q, v, counters: dict | None = None) -> Result:
        """The Result of the first ``n`` recorded rows, the final state (q, v).

        ``counters`` (``calls``, ``guard_hits``) override the controller's own counts (the
        batched simulator counts per run); by default this run's share of them.
        """
        nq, nv, model = self.nq, self.nv, self.model
        columns = np.split(recording.log[:n], [nq, nq + nv, nq + 2 * nv], axis=1)
        q_log, v_log, tau_log, s_log = (np.ascontiguousarray(c) for c in columns)
        q_ref, v_ref = recording.q_ref[:n], recording.v_ref[:n]
        if self.vector_space:
            with np.errstate(over="ignore"):  # a diverged run's last rows may be near 1e308
                e = q_log - q_ref
        else:
            e = np.array([pin.difference(model, r, x) for r, x in zip(q_ref, q_log, strict=True)])
            e = e.reshape(n, nv)
        settings = self.settings()
        if counters is None:
            counters = {name: int(getattr(self.law, name)) - before
                        for name, before in self.counters.items()}
        settings.update(counters)
        t = (np.arange(n) * self.every) * self.dt  # made here, after the memory check
        return Result(t=t, q=q_log, v=v_log, tau=tau_log, q_ref=q_ref, v_ref=v_ref,
                      e=e, s=s_log, q_final=np.array(q, dtype=float),
                      v_final=np.array(v, dtype=float), settings=settings)

    def diverged(self, k: int, message: str, q, v, recording: Recording, joint=None,
                 ) -> SimulationDivergedError:
        """The error of the run stopped at instant k, with what was recorded up to it."""
        partial = self.result(recording, recording.recorded(k), q, v, counters={})
        hint = "" if self.friction_step() is not None else divergence_hint(  # no RK4 limit
            self.stiffness, self.dt, self.substeps,
            getattr(self.plant, "without_damping",
                    "joint_dynamics=False for the plant and the controller"))
        return diverged_error(self.model, k, self.dt, message, np.asarray(q), np.asarray(v),
                              joint, partial, hint)
