"""A closed-loop experiment as data: robot, controller, reference, perturbations, timing.

A :class:`Scenario` is what ``nftsmc-pin simulate`` runs, read from a TOML file and/or
command-line options, and what studies will sample. Every field has a default, so a
scenario names only what differs. Every value is checked on construction: a value of the
wrong type (``urdf = 5``, ``payload = "heavy"``, a seed of -1 or 2.7, an unknown gain) is an
:class:`~nftsmc_pin.exceptions.InvalidInputError` naming the key. Example TOML (every key
optional but ``urdf``, a path or an example-robot-data name such as ``"ur5"``)::

    urdf = "urdf/two_link.urdf"
    controller = "nftsmc"              # nftsmc | smc | tsmc | computed_torque | module:Class
    duration = 5.0                     # [s]
    dt = 1e-3                          # [s] control period
    substeps = 8                       # RK4 steps per period (default: automatic)
    allow_outside_limits = false       # true: run a reference outside the URDF's limits
    plant_engine = "pinocchio"         # or "mujoco": MuJoCo steps the robot (docs/mujoco.md)
    [gains]                            # the controller's keyword arguments
    K = 0.5
    k1 = [5.0, 4.0]
    [reference]                        # inside (the default) | sinusoid | quintic | hold
    kind = "sinusoid"                  # | excitation | waypoints | recorded (docs/references.md)
    amplitude = 0.3                    # [rad]
    frequency = 0.2                    # [Hz]
    [plant]
    payload = 0.5                      # [kg] at payload_frame (default: the last frame)
    mass_scale = 1.2
    [disturbance]                      # constant, step, step_time, sine, sine_frequency,
    sine = 2.0                         # random, random_seed [N m, s, Hz]
    sine_frequency = 1.0
    [friction]
    viscous = 0.1
    coulomb = 0.2
    [noise]
    q_std = 1e-4
    v_std = 1e-3
    seed = 1
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..checks import _got, _short, jsonable, per_joint, read_text
from ..controllers.registry import check_gain_names, law_class, law_names, make_controller
from ..exceptions import InvalidInputError
from ..model.cache import cached
from ..model.loader import load_model
from ..model.perturb import add_payload, scale_inertias
from ..model.robots import resolve_urdf
from ..sim.disturbance import (
    ConstantTorque,
    Friction,
    MeasurementNoise,
    RandomTorque,
    SinusoidTorque,
    StepTorque,
    SumTorque,
)
from ..sim.excitation import ExcitationReference
from ..sim.loop import simulate
from ..sim.recorded import RECORDING_FILE_LIMIT, RecordedReference, read_columns
from ..sim.reference import QuinticReference, SinusoidReference, default_reference
from ..sim.result import Result
from ..sim.stability import MAX_SUBSTEPS
from ..sim.waypoints import WaypointReference

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

_SECTIONS = {"reference", "plant", "disturbance", "friction", "noise", "gains", "mujoco"}

#: Keys of the sections whose values are not numbers (or lists of numbers), and their kind.
_TEXT_KEYS = {("reference", "kind"), ("plant", "payload_frame"), ("mujoco", "integrator")}
#: Keys of the references from data: a file's path, words, rows of numbers, joint names.
_DATA_KEYS = {("reference", "file"): "a string (a CSV file's path)",
              ("reference", "outside"): "a string (refuse or hold)",
              ("reference", "column"): "a string (the CSV columns' prefix, q or q_ref)",
              ("reference", "points"): "rows of numbers (one per waypoint) or 'a,b;c,d'",
              ("reference", "velocities"): "rows of numbers (one per waypoint) or 'a,b;c,d'",
              ("reference", "joints"): "a list of joint names"}
#: Keys that take true or false (the MuJoCo plant's switches).
_FLAG_KEYS = {("mujoco", "contacts"), ("mujoco", "joint_limits"), ("mujoco", "damping")}
#: Keys that take one number, not one per joint.
_SCALAR_KEYS = {("plant", "payload"), ("disturbance", "step_time"), ("mujoco", "timestep"),
                ("mujoco", "point_mass_inertia")}
#: Keys that take a non-negative integer (seeds of random generators).
_SEED_KEYS = {("disturbance", "random_seed"), ("noise", "seed")}
#: Gains that take an integer (the sign function's order j; None is the exact sign).
_INTEGER_GAINS = {"j"}


def _kind(value) -> str:
    if _is_real(value) and not _fits(value):  # a 401-digit integer: never printed whole
        return _got(value)
    return f"{_short(value)} ({type(value).__name__})"


def _is_real(value) -> bool:
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and not isinstance(value, np.bool_))


def _fits(value) -> bool:
    """Whether the real number ``value`` is a double (a TOML integer may not be: 10**400)."""
    try:
        float(value)
    except OverflowError:
        return False
    return True


def _is_number(value) -> bool:
    """A real number that a double holds (not a bool)."""
    return _is_real(value) and _fits(value)


def _is_numbers(value) -> bool:
    """A number, or a non-empty list (or 1-D array) of numbers."""
    if isinstance(value, np.ndarray):
        return value.ndim <= 1 and value.size > 0 and np.issubdtype(value.dtype, np.number)
    if isinstance(value, (list, tuple)):
        return bool(value) and all(_is_number(item) for item in value)
    return _is_number(value)


def _is_data(key: str, value) -> bool:
    """Whether ``value`` has the type of the reference key ``key`` (see :data:`_DATA_KEYS`)."""
    if key in ("points", "velocities"):
        return isinstance(value, str) or _is_numbers(value) or (
            isinstance(value, (list, tuple)) and bool(value) and all(map(_is_numbers, value)))
    if key == "joints":
        return isinstance(value, str) or (isinstance(value, (list, tuple))
                                          and all(isinstance(n, str) for n in value))
    return isinstance(value, str)


def _integral(value) -> bool:
    """An integer, or a float with an integral value (an integer of any size: a seed)."""
    if isinstance(value, numbers.Integral):
        return _is_real(value)
    return _is_number(value) and math.isfinite(value) and float(value).is_integer()


def check_scenario_values(values: dict) -> None:
    """Check the types of a scenario's values, naming the key of the first wrong one.

    Numbers are real numbers a double holds, or lists of them (one per joint); text keys
    are strings; the ``[mujoco]`` switches are true or false; seeds are non-negative
    integers (2.7 is refused, not truncated); ``j`` is an integer or None;
    ``torque_limit`` may also be ``"urdf"``. What the values mean is checked where they
    are used, by the API (:class:`~nftsmc_pin.mujoco.plant.MujocoPlant`'s ``integrator``
    name, a law's ``torque_limit``), with the same messages.

    Raises:
        InvalidInputError: a value of the wrong type, e.g. ``urdf = 5`` or
            ``payload = "heavy"``.
    """
    def fail(key: str, wanted: str, value) -> None:
        raise InvalidInputError(f"scenario {key} must be {wanted}; got {_kind(value)}")

    if "urdf" in values and not isinstance(values["urdf"], (str, os.PathLike)):
        fail("'urdf'", "the path of a URDF file (a string)", values["urdf"])
    if "controller" in values and not isinstance(values["controller"], str):
        fail("'controller'", f"one of {', '.join(law_names())} or module:Class",
             values["controller"])
    locked = values.get("lock_joints", [])
    if not (isinstance(locked, str) or (isinstance(locked, (list, tuple))
                                        and all(isinstance(n, str) for n in locked))):
        fail("'lock_joints'", "a list of joint names", locked)
    for key in ("duration", "dt"):
        if key in values and not (_is_number(values[key]) and math.isfinite(values[key])
                                  and values[key] > 0):
            fail(f"'{key}'", "a positive number [s]", values[key])
    substeps = values.get("substeps")
    if substeps is not None and not (_integral(substeps) and _fits(substeps)
                                     and 1 <= substeps <= MAX_SUBSTEPS):
        fail("'substeps'", f"an integer from 1 to {MAX_SUBSTEPS} (or absent: automatic)",
             substeps)
    if not isinstance(values.get("allow_outside_limits", False), bool):
        fail("'allow_outside_limits'", "true or false", values["allow_outside_limits"])
    if "initial_error" in values and not _is_numbers(values["initial_error"]):
        fail("'initial_error'", "a number or a list of numbers [rad]", values["initial_error"])
    limit = values.get("actuator_limit")
    if not (limit is None or limit == "urdf" or _is_numbers(limit)):
        fail("'actuator_limit'", "'urdf', a number or a list of numbers [N m]", limit)
    for section in _SECTIONS & set(values):
        table = values[section]
        if not isinstance(table, dict):
            fail(f"[{section}]", "a table of keys", table)
        for key, value in table.items():
            wanted = _wanted(section, key, value)
            if wanted is not None:
                fail(f"[{section}] {key}", wanted, value)


def _wanted(section: str, key: str, value) -> str | None:
    """What the value of ``[section] key`` must be, if ``value`` is not that; else None."""
    if (section, key) in _TEXT_KEYS:
        return None if isinstance(value, str) else "a string"
    if (section, key) in _DATA_KEYS:
        return None if _is_data(key, value) else _DATA_KEYS[section, key]
    if (section, key) in _FLAG_KEYS:
        return None if isinstance(value, bool) else "true or false"
    if (section, key) in _SEED_KEYS:
        return None if _integral(value) and value >= 0 else "a non-negative integer (a seed)"
    if (section, key) in _SCALAR_KEYS:
        return None if _is_number(value) else "a number"
    if section == "gains" and key in _INTEGER_GAINS:
        return (None if value is None or _integral(value)
                else "an integer (or none: the exact sign)")
    if section == "gains" and (value is None or (key in ("torque_limit", "hold_period")
                                                 and isinstance(value, str))):
        return None  # torque_limit = "urdf", hold_period = "dt" or "none": the law checks them
    return None if _is_numbers(value) else "a number or a list of numbers"


@dataclass
class Scenario:
    """One closed-loop experiment; :meth:`run` simulates it.

    Attributes:
        urdf: the robot's URDF (both the controller's nominal model and the plant's base).
        lock_joints: joints locked at their neutral position (e.g. the Panda's fingers).
        controller: a law's name (:func:`~nftsmc_pin.controllers.registry.law_names`), or
            ``"module:Class"`` for a law of your own.
        gains: the controller's keyword arguments; none: the library's sliding-mode laws take
            gains designed for the robot at ``dt`` (docs/any_urdf.md); some: the unnamed
            ones keep the law's fixed defaults (the paper's values).
        reference: ``{"kind": "inside", "amplitude", "frequency", "phase", "margin"}``
            (the default, 0.3 rad at 0.2 Hz: a sinusoid fitted inside each joint's range,
            :func:`~nftsmc_pin.sim.reference.default_reference`, with room for
            ``initial_error``), ``{"kind": "sinusoid", "offset", "amplitude", "frequency",
            "phase"}`` (the default kind when a table names none),
            ``{"kind": "quintic", "start", "goal", "move_time", "t_start"}`` or
            ``{"kind": "hold"}``, or ``{"kind": "excitation", "amplitude", "period",
            "harmonics", "seed", "margin"}`` (a sum of sines fitted inside the limits, to
            identify from: :meth:`~nftsmc_pin.sim.excitation.ExcitationReference.inside`);
            angles [rad], frequency [Hz], times [s]. Around the
            neutral configuration, in the tangent space. From data: ``{"kind": "waypoints",
            "times", "points"}`` or ``{"kind": "recorded", "file"}`` (:func:`data_reference`).
        initial_error: q0 = q_ref(0) ⊕ initial_error [rad] (scalar or per joint); v0 = v_ref(0).
        plant: ``payload`` [kg], ``payload_frame``, ``mass_scale`` (scalar or per body).
        disturbance: ``constant``, ``step`` (from ``step_time``), ``sine`` (at
            ``sine_frequency`` Hz) and ``random`` (std, with ``random_seed``) [N m].
        friction: ``viscous`` [N m s/rad], ``coulomb`` [N m].
        noise: ``q_std`` [rad], ``v_std`` [rad/s], ``seed``.
        duration, dt, substeps: simulated time and control period [s], RK4 steps per period
            (None: automatic, stable for the plant's damping; a given number wins).
        allow_outside_limits: run a reference (or q0) outside the URDF's limits, which is
            refused otherwise (:func:`~nftsmc_pin.sim.loop.simulate`).
        actuator_limit: None, "urdf" or limits [N m] applied to the plant's input.
        plant_engine: ``"pinocchio"`` (our RK4 on Pinocchio) or ``"mujoco"`` (a
            :class:`~nftsmc_pin.mujoco.plant.MujocoPlant` of the same URDF; the ``plant``
            perturbations are written into its inertias).
        mujoco: the MuJoCo plant's options (``contacts``, ``joint_limits``, ``damping``,
            ``integrator``, ``timestep``, ``point_mass_inertia``).
    """

    urdf: str
    lock_joints: list = field(default_factory=list)
    controller: str = "nftsmc"
    gains: dict = field(default_factory=dict)
    reference: dict = field(default_factory=lambda: {"kind": "inside", "amplitude": 0.3,
                                                      "frequency": 0.2})
    initial_error: object = 0.1
    plant: dict = field(default_factory=dict)
    disturbance: dict = field(default_factory=dict)
    friction: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)
    duration: float = 5.0
    dt: float = 1e-3
    substeps: int | None = None
    actuator_limit: object = None
    allow_outside_limits: bool = False
    plant_engine: str = "pinocchio"
    mujoco: dict = field(default_factory=dict)

    def __post_init__(self):
        check_scenario_values(vars(self))
        self.urdf = str(self.urdf)  # a Path is welcome; plain data is what studies store
        if isinstance(self.lock_joints, str):  # one name is one joint
            self.lock_joints = [self.lock_joints]
        self._check_gain_names()

    @classmethod
    def from_dict(cls, values: dict, base: Path | None = None) -> Scenario:
        """Build a scenario from plain data (a parsed TOML file), checking the keys.

        A relative ``urdf`` is taken relative to ``base`` (the TOML file's folder) when it
        exists there; a ``[reference] file`` is made absolute (``~`` expanded, a relative
        one taken from ``base``); a robot's name that is not a file (``urdf = "ur10"``) is
        that robot of example-robot-data (:func:`nftsmc_pin.model.robots.resolve_urdf`, the
        command line's resolver: an unknown name is an error listing close names).
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise InvalidInputError(f"unknown scenario key(s) {unknown}; known: {sorted(known)}")
        if "urdf" not in values:
            raise InvalidInputError("a scenario needs 'urdf', the path of the robot's URDF")
        check_scenario_values(values)
        values = dict(values)
        values["urdf"] = resolve_urdf(values["urdf"], base)
        if isinstance(values.get("reference", {}).get("file"), str):
            file = Path(values["reference"]["file"]).expanduser()  # relative to the scenario
            values["reference"] = {**values["reference"], "file": str(  # file; resolved: the
                (Path(base) / file if base is not None else file).resolve())}  # same anywhere
        return cls(**values)

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a scenario from a TOML file."""
        return cls.from_dict(read_toml(path, "scenario"), base=Path(path).parent)

    def nominal_model(self) -> pin.Model:
        """The controller's model, loaded from the URDF."""
        return load_model(self.urdf, lock_joints=self.lock_joints)

    def cached_nominal_model(self) -> pin.Model:
        """:meth:`nominal_model`, loaded once per process and file content (studies' workers).

        The model is shared: treat it as read-only.
        """
        return cached("model", self.urdf, tuple(self.lock_joints), self.nominal_model)

    def plant_model(self, nominal: pin.Model) -> pin.Model:
        """The simulated robot: the nominal model with the ``plant`` perturbations."""
        options = dict(self.plant)
        unknown = sorted(set(options) - {"payload", "payload_frame", "mass_scale"})
        if unknown:
            raise InvalidInputError(f"unknown [plant] key(s) {unknown}")
        plant = scale_inertias(nominal, options.get("mass_scale", 1.0))
        if options.get("payload"):
            plant = add_payload(plant, float(options["payload"]), options.get("payload_frame"))
        return plant

    def engine_plant(self, plant: pin.Model):
        """The plant ``simulate`` steps: ``plant`` itself, or its MuJoCo counterpart."""
        if self.plant_engine == "pinocchio":
            if self.mujoco:
                raise InvalidInputError("scenario [mujoco] options need plant_engine = 'mujoco'")
            return plant
        if self.plant_engine != "mujoco":
            raise InvalidInputError(f"plant_engine must be 'pinocchio' or 'mujoco'; got "
                                    f"{self.plant_engine!r}")
        from ..mujoco.plant import cached_plant

        mujoco_plant = cached_plant(self.urdf, self.lock_joints, self.mujoco)
        return mujoco_plant.with_inertias(plant) if self.plant else mujoco_plant

    def make_controller(self, nominal: pin.Model):
        """The controller on the nominal model, with its defaults unless overridden.

        Raises:
            InvalidInputError: an unknown controller or gain (the message lists the known).
        """
        return make_controller(self.controller, nominal, self.gains, dt=self.dt)

    def _check_gain_names(self) -> None:
        try:
            cls = law_class(self.controller)
        except InvalidInputError:
            return  # make_controller says why (an unknown name, a module not found)
        check_gain_names(cls, self.gains)

    def make_reference(self, model: pin.Model | None = None):
        """The reference trajectory object of :mod:`nftsmc_pin.sim.reference`.

        ``model`` (the robot) is needed by the kind ``inside``, fitted in its limits.
        """
        spec = dict(self.reference)
        kind = spec.pop("kind", "sinusoid")
        try:
            if kind == "inside":
                if model is None:
                    raise InvalidInputError("reference kind 'inside' is fitted in the robot's "
                                            "limits: make_reference(model) needs the model")
                return default_reference(model, initial_error=self.initial_error, **spec)
            if kind == "excitation":  # a sum of sines fitted in the limits, to identify from
                if model is None:
                    raise InvalidInputError("reference kind 'excitation' is fitted in the "
                                            "robot's limits: make_reference(model) needs the model")
                return ExcitationReference.inside(model, initial_error=self.initial_error, **spec)
            if kind == "sinusoid":
                return SinusoidReference(**spec)
            if kind == "quintic":
                if "move_time" in spec:
                    spec["duration"] = spec.pop("move_time")
                return QuinticReference(**spec)
            if kind in ("waypoints", "recorded"):
                return data_reference(kind, spec)
        except TypeError as exc:
            raise InvalidInputError(f"bad [reference] keys for kind {kind!r}: {exc}") from exc
        if kind == "hold" and not spec:  # the neutral configuration, held
            return SinusoidReference()
        raise InvalidInputError(f"unknown reference kind {kind!r} (inside, sinusoid, quintic, "
                                "hold, excitation, waypoints, recorded) or extra keys "
                                f"{sorted(spec)}")

    def make_disturbance(self):
        """The sum of the ``disturbance`` entries, or None."""
        spec = dict(self.disturbance)
        parts = []
        if "constant" in spec:
            parts.append(ConstantTorque(spec.pop("constant")))
        if "step" in spec:
            parts.append(StepTorque(spec.pop("step"), float(spec.pop("step_time", 0.0))))
        if "sine" in spec:
            parts.append(SinusoidTorque(spec.pop("sine"), spec.pop("sine_frequency", 1.0)))
        if "random" in spec:
            parts.append(RandomTorque(spec.pop("random"), seed=int(spec.pop("random_seed", 0))))
        for key, owner in (("random_seed", "random"), ("sine_frequency", "sine"),
                           ("step_time", "step")):
            if key in spec:
                raise InvalidInputError(f"[disturbance] {key} belongs to '{owner}', which is "
                                        "not set")
        if spec:
            raise InvalidInputError(f"unknown [disturbance] key(s) {sorted(spec)}")
        return SumTorque(parts) if parts else None

    def prepare(self, nominal: pin.Model | None = None) -> Prepared:
        """Build everything a run needs (``nominal`` saves reloading the URDF)."""
        nominal = self.nominal_model() if nominal is None else nominal
        engine_plant = self.engine_plant(self.plant_model(nominal))
        plant = getattr(engine_plant, "model", engine_plant)  # Pinocchio's view of it
        reference = self.make_reference(nominal)  # the nominal robot's: every run's the same
        q_ref0, v_ref0, _ = reference.at(plant, 0.0)
        error = per_joint("scenario", "initial_error", self.initial_error, plant.nv)
        try:
            friction = Friction(**self.friction) if self.friction else None
            noise = MeasurementNoise(**self.noise) if self.noise else None
        except TypeError as exc:
            raise InvalidInputError(f"bad [friction] or [noise] keys: {exc}") from exc
        return Prepared(plant=engine_plant, controller=self.make_controller(nominal),
                        reference=reference, q0=pin.integrate(plant, q_ref0, error),
                        v0=v_ref0, disturbance=self.make_disturbance(), friction=friction,
                        noise=noise)

    def run(self, progress=None, nominal: pin.Model | None = None) -> Result:
        """Load the models, build everything and simulate (the settings record the scenario)."""
        run = self.prepare(nominal)
        result = simulate(run.plant, run.controller, run.reference, run.q0, run.v0,
                          self.duration, self.dt, substeps=self.substeps,
                          disturbance=run.disturbance, friction=run.friction, noise=run.noise,
                          actuator_limit=self.actuator_limit, progress=progress,
                          allow_outside_limits=self.allow_outside_limits)
        result.settings["scenario"] = jsonable(dataclasses.asdict(self))
        return result


@dataclass
class Prepared:
    """The objects of one run of a scenario, ready for :func:`~nftsmc_pin.sim.loop.simulate`."""

    plant: object  # a pin.Model or a MujocoPlant
    controller: object
    reference: object
    q0: np.ndarray
    v0: np.ndarray
    disturbance: object
    friction: object
    noise: object


def data_reference(kind: str, spec: dict):
    """The reference of ``[reference] kind = "waypoints"`` or ``"recorded"`` (its other keys).

    ``waypoints``: ``times`` [s] and ``points`` (rows, one per waypoint; on the command line
    ``points=0,0;0.5,0.2``), optionally ``velocities``, ``joints``, ``max_velocity``,
    ``max_acceleration`` (:class:`~nftsmc_pin.sim.waypoints.WaypointReference`), or
    ``file`` (a CSV of ``t`` and ``q.<joint>`` columns: its rows are the waypoints).
    ``recorded``: ``file`` (such a CSV, e.g. a run's ``result.csv``), optionally
    ``column`` (``q`` or ``q_ref``), ``noise`` [rad], ``outside`` (``refuse`` or ``hold``)
    (:class:`~nftsmc_pin.sim.recorded.RecordedReference`). A relative ``file`` in a
    scenario file is taken relative to that file's folder.

    Raises:
        InvalidInputError: a key missing or of the wrong kind (the reference's own checks).
        TypeError: an unknown key (:meth:`Scenario.make_reference` names it).
    """
    spec = dict(spec)
    for key in ("points", "velocities"):
        if isinstance(spec.get(key), str):
            spec[key] = _rows(key, spec[key])
    if isinstance(spec.get("joints"), str):
        spec["joints"] = spec["joints"].split(",")
    if "file" in spec:
        path, column = spec.pop("file"), spec.pop("column", "q")
        clash = sorted({"t", "q", "times", "points", "joints"} & set(spec))
        if clash:
            raise InvalidInputError(f"[reference] file = gives the times, the positions and "
                                    f"the joint names; drop {', '.join(clash)}")
        if kind == "recorded":
            return _recording(path, column, spec)
        t, q, joints = read_columns(path, column)
        return WaypointReference(times=t, points=q, joints=joints, **spec)
    if kind == "recorded":
        raise InvalidInputError("reference kind 'recorded' needs file = a CSV file of t and "
                                "q.<joint> columns (as a run's result.csv)")
    if "times" not in spec or "points" not in spec:
        raise InvalidInputError("reference kind 'waypoints' needs times = [s] and points = "
                                "(one row per time), or file = a CSV file of them")
    return WaypointReference(**spec)


def _recording(path, column: str, spec: dict) -> RecordedReference:
    """The recording's reference, fitted once per process for one file content and options.

    A study's runs each build their reference: the file's digest is kept by its status
    (:func:`~nftsmc_pin.model.cache.file_sha256`), not read and fitted again.
    The reference is shared: treat it as read-only.
    """
    def build() -> RecordedReference:
        return RecordedReference.from_csv(path, column, **spec)

    if not isinstance(path, str | os.PathLike):
        return build()  # its own refusal
    return cached("recorded", path, (column, repr(sorted(spec.items()))), build,
                  RECORDING_FILE_LIMIT, "recorded trajectory")


def _rows(key: str, text: str) -> list:
    """``"0,0;0.5,0.2"`` -> ``[[0.0, 0.0], [0.5, 0.2]]`` (rows by ';', columns by ',')."""
    try:
        return [[float(x) for x in row.split(",")] for row in text.split(";")]
    except ValueError:
        raise InvalidInputError(f"[reference] {key} must be rows of numbers, e.g. "
                                f"'0,0;0.5,0.2' (rows by ';'); got {text!r}") from None


def read_toml(path: str | Path, what: str) -> dict:
    """The tables of a TOML file (a leading UTF-8 byte-order mark is allowed).

    Read by :func:`nftsmc_pin.checks.read_text`: a FIFO or a device is refused at once,
    and a file over :data:`~nftsmc_pin.checks.TEXT_FILE_LIMIT` is refused unread.

    Raises:
        InvalidInputError: the file is missing, a folder, not a regular file, too large,
            unreadable, not text (UTF-8) or not valid TOML.
    """
    text = read_text(path, what, "TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{path}: not valid TOML: {exc}") from exc
