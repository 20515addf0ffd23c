"""nftsmc-pin: robust sliding-mode torque control of robot manipulators on Pinocchio.

Implements the controller of L. Chaouech, M. Soltani, A. J. Telmoudi and A. Chaari,
"Scalar Sign Function-Based NFTSMC for 2-DOF Robotic Arms", and its baselines, for any
fixed-base URDF.

The two verbs are at the top level: ``nf.NFTSMC(model, ...).compute(...)`` and
``nf.simulate(plant, controller, reference, q0, v0, duration, dt)``, with ``nf.metrics(result)``.
``nftsmc_pin.simulate`` and ``nftsmc_pin.metrics`` stay the modules they always were (so
``from nftsmc_pin.simulate import Result`` and ``import nftsmc_pin.metrics`` keep working);
calling either module calls its function of the same name.
"""

import sys as _sys
import types as _types

from . import metrics as _metrics_module
from . import simulate as _simulate_module
from .controllers import NFTSMC, SMC, TSMC, ComputedTorque, Controller, NFTSMCTerms
from .disturbance import (
    ConstantTorque,
    ExternalTorque,
    Friction,
    MeasurementNoise,
    RandomTorque,
    SinusoidTorque,
    StepTorque,
    SumTorque,
)
from .dynamics import coriolis_matrix, gravity, mass_matrix, nonlinear_effects
from .exceptions import (
    InvalidGainError,
    InvalidInputError,
    ModelError,
    NftsmcError,
    NonFiniteInputError,
    NumericalError,
    UnsupportedModelError,
    URDFModelError,
    URDFNotFoundError,
    URDFParseError,
)
from .metrics import Metrics
from .model import load_model
from .paper import paper_urdf
from .reference import QuinticReference, Reference, SinusoidReference
from .robots import example_robot_urdf
from .signs import sig, sign_j
from .simulate import Result


class _CallableModule(_types.ModuleType):
    """A module that, called, calls its function of the same name (``nf.simulate(...)``).

    ``nftsmc_pin.simulate`` must stay a module (users import ``Result`` from it, pickle finds
    classes through it, ``import nftsmc_pin.simulate as m`` reads the package attribute), and
    ``nf.simulate(...)`` must run a simulation: the module object does both.
    """

    def _function(self):
        return self.__dict__[self.__name__.rpartition(".")[2]]

    def __call__(self, *args, **kwargs):
        return self._function()(*args, **kwargs)

    @property
    def __signature__(self):  # inspect.signature(nf.simulate) shows the function's
        import inspect

        return inspect.signature(self._function())


for _module in (_simulate_module, _metrics_module):
    _module.__class__ = _CallableModule
simulate = _sys.modules[__name__ + ".simulate"]
metrics = _sys.modules[__name__ + ".metrics"]
del _module

__version__ = "0.1.0"

__all__ = [
    "NFTSMC",
    "SMC",
    "TSMC",
    "ComputedTorque",
    "ConstantTorque",
    "Controller",
    "ExternalTorque",
    "Friction",
    "InvalidGainError",
    "InvalidInputError",
    "MeasurementNoise",
    "Metrics",
    "ModelError",
    "NFTSMCTerms",
    "NftsmcError",
    "NonFiniteInputError",
    "NumericalError",
    "QuinticReference",
    "RandomTorque",
    "Reference",
    "Result",
    "SinusoidReference",
    "SinusoidTorque",
    "StepTorque",
    "SumTorque",
    "URDFModelError",
    "URDFNotFoundError",
    "URDFParseError",
    "UnsupportedModelError",
    "__version__",
    "coriolis_matrix",
    "example_robot_urdf",
    "gravity",
    "load_model",
    "mass_matrix",
    "metrics",
    "nonlinear_effects",
    "paper_urdf",
    "sig",
    "sign_j",
    "simulate",
]
