"""nftsmc-pin: robust sliding-mode torque control of robot manipulators on Pinocchio.

Implements the controller of L. Chaouech, M. Soltani, A. J. Telmoudi and A. Chaari,
"Scalar Sign Function-Based NFTSMC for 2-DOF Robotic Arms", and its baselines, for any
fixed-base URDF.

Everything a user calls is here, each verb a function::

    import nftsmc_pin as nf

    model = nf.load_model("robot.urdf")
    tau = nf.NFTSMC(model).compute(q, v, q_ref, v_ref, a_ref)
    result = nf.simulate(model, nf.NFTSMC(model), reference, q0, v0, duration, dt)
    nf.metrics(result)
    table = nf.monte_carlo(study, ["nftsmc", "smc", MyLaw])
    best = nf.tune("smc", study, bounds={"K": (1.0, 50.0)})
    gains = nf.design(model, "nftsmc", nf.Uncertainty(payload=(0.0, 2.0)), dt=1e-3)
    found = nf.identify(model, ["run.csv"], "tool0", friction=True)
    budget = nf.Uncertainty.from_identification(found, confidence=0.99)

The studies, the robust design, the identification, the robot loop and the MuJoCo plant
are imported on first use (``nf.tune`` loads SciPy's optimiser, ``nf.MujocoPlant`` needs the
``mujoco`` extra only to build a plant). docs/architecture.md maps the modules behind these
names.
"""

import importlib as _importlib

from . import _moved
from . import processes as _processes  # noqa: F401 - first: a folder numba can cache in
from .controllers import suited as _suited
from .controllers.base import Controller
from .controllers.computed_torque import ComputedTorque
from .controllers.nftsmc import NFTSMC, NFTSMCTerms
from .controllers.registry import law_names, register_law
from .controllers.signs import sig, sign_j
from .controllers.smc import SMC
from .controllers.tsmc import TSMC
from .exceptions import (
    BudgetError,
    CacheWarning,
    DefaultGainsWarning,
    DesignError,
    DiscretizationWarning,
    EngineNotice,
    EngineUnavailableError,
    IdentificationError,
    InsufficientMemoryError,
    InvalidGainError,
    InvalidInputError,
    MissingExtraError,
    ModelError,
    ModelWarning,
    NftsmcError,
    NonFiniteInputError,
    NumericalError,
    ReferenceWarning,
    ResultsFileWarning,
    ResultsWriteError,
    RobotError,
    RobotInterrupted,
    RunFailedError,
    SafetyWarning,
    SimulationDivergedError,
    StudyLockedError,
    UnsafeMeshPathError,
    UnsupportedModelError,
    URDFModelError,
    URDFNotFoundError,
    URDFParseError,
    WorkerDiedError,
    WorkNotice,
)
from .model.dynamics import coriolis_matrix, gravity, mass_matrix, nonlinear_effects
from .model.loader import load_model
from .model.perturb import add_payload, scale_inertias
from .model.robots import example_robot_urdf, robot_names
from .paper import paper_urdf
from .sim.disturbance import (
    ConstantTorque,
    ExternalTorque,
    Friction,
    MeasurementNoise,
    RandomTorque,
    SinusoidTorque,
    StepTorque,
    SumTorque,
)
from .sim.excitation import ExcitationReference
from .sim.loop import simulate
from .sim.metrics import Metrics, metrics
from .sim.recorded import RecordedReference
from .sim.reference import QuinticReference, Reference, SinusoidReference, default_reference
from .sim.result import Result, read_csv
from .sim.waypoints import WaypointReference

__version__ = "0.1.0"

_moved.install()  # the old import paths of modules that moved (with a DeprecationWarning)


def _suited_gains(model, law: str, dt: float, joint_dynamics: bool, conditions=None):
    """The gains of a law built without any, and its note: the robust design's default rule.

    The robust design sits above the laws it designs, so the laws cannot import it: the
    package binds it here, and imports it on the first law built without gains.
    """
    defaults = _importlib.import_module("nftsmc_pin.robust.defaults")
    return defaults.gains_and_note(model, law, dt, joint_dynamics, conditions)


_suited.install(_suited_gains)

#: Names loaded on first use: their module, and the name in it.
_LAZY = {
    "Cost": "nftsmc_pin.study.tuning",
    "Design": "nftsmc_pin.robust.guarantee",
    "Faults": "nftsmc_pin.robot.simulated",
    "Guarantee": "nftsmc_pin.robust.guarantee",
    "Identification": "nftsmc_pin.identification.result",
    "MujocoPlant": "nftsmc_pin.mujoco.plant",
    "Robot": "nftsmc_pin.robot.protocol",
    "RobotState": "nftsmc_pin.robot.protocol",
    "SafeStop": "nftsmc_pin.robot.safety",
    "Safety": "nftsmc_pin.robot.safety",
    "Scenario": "nftsmc_pin.study.scenario",
    "SimulatedRobot": "nftsmc_pin.robot.simulated",
    "Study": "nftsmc_pin.study.samples",
    "StudyTable": "nftsmc_pin.study.table",
    "TuneResult": "nftsmc_pin.study.tuning",
    "Uncertainty": "nftsmc_pin.robust.budget",
    "VerifyReport": "nftsmc_pin.robust.verify",
    "bench_controller": "nftsmc_pin.robot.bench",
    "control_loop": "nftsmc_pin.robot.loop",
    "default_budget": "nftsmc_pin.robust.defaults",
    "design": "nftsmc_pin.robust.designer",
    "identify": "nftsmc_pin.identification.estimate",
    "suited_gains": "nftsmc_pin.robust.defaults",
    "monte_carlo": "nftsmc_pin.study.montecarlo",
    "tune": "nftsmc_pin.study.tuning",
    "verify": "nftsmc_pin.robust.verify",
}


def __getattr__(name: str):
    """The names of :data:`_LAZY`, imported when first asked for."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value  # once: later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "NFTSMC",
    "SMC",
    "TSMC",
    "BudgetError",
    "CacheWarning",
    "ComputedTorque",
    "ConstantTorque",
    "Controller",
    "Cost",
    "DefaultGainsWarning",
    "Design",
    "DesignError",
    "DiscretizationWarning",
    "EngineNotice",
    "EngineUnavailableError",
    "ExcitationReference",
    "ExternalTorque",
    "Faults",
    "Friction",
    "Guarantee",
    "Identification",
    "IdentificationError",
    "InsufficientMemoryError",
    "InvalidGainError",
    "InvalidInputError",
    "MeasurementNoise",
    "Metrics",
    "MissingExtraError",
    "ModelError",
    "ModelWarning",
    "MujocoPlant",
    "NFTSMCTerms",
    "NftsmcError",
    "NonFiniteInputError",
    "NumericalError",
    "QuinticReference",
    "RandomTorque",
    "RecordedReference",
    "Reference",
    "ReferenceWarning",
    "Result",
    "ResultsFileWarning",
    "ResultsWriteError",
    "Robot",
    "RobotError",
    "RobotInterrupted",
    "RobotState",
    "RunFailedError",
    "SafeStop",
    "Safety",
    "SafetyWarning",
    "Scenario",
    "SimulatedRobot",
    "SimulationDivergedError",
    "SinusoidReference",
    "SinusoidTorque",
    "StepTorque",
    "Study",
    "StudyLockedError",
    "StudyTable",
    "SumTorque",
    "TuneResult",
    "URDFModelError",
    "URDFNotFoundError",
    "URDFParseError",
    "Uncertainty",
    "UnsafeMeshPathError",
    "UnsupportedModelError",
    "VerifyReport",
    "WaypointReference",
    "WorkNotice",
    "WorkerDiedError",
    "__version__",
    "add_payload",
    "bench_controller",
    "control_loop",
    "coriolis_matrix",
    "default_budget",
    "default_reference",
    "design",
    "example_robot_urdf",
    "gravity",
    "identify",
    "law_names",
    "load_model",
    "mass_matrix",
    "metrics",
    "monte_carlo",
    "nonlinear_effects",
    "paper_urdf",
    "read_csv",
    "register_law",
    "robot_names",
    "scale_inertias",
    "sig",
    "sign_j",
    "simulate",
    "suited_gains",
    "tune",
    "verify",
]
