"""nftsmc-pin: robust sliding-mode torque control of robot manipulators on Pinocchio.

Implements the controller of L. Chaouech, M. Soltani, A. J. Telmoudi and A. Chaari,
"Scalar Sign Function-Based NFTSMC for 2-DOF Robotic Arms", and its baselines, for any
fixed-base URDF.
"""

from .controllers import NFTSMC, SMC, TSMC, ComputedTorque, Controller, NFTSMCTerms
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
from .model import load_model
from .paper import paper_urdf
from .robots import example_robot_urdf
from .signs import sig, sign_j

__version__ = "0.1.0"

__all__ = [
    "NFTSMC",
    "SMC",
    "TSMC",
    "ComputedTorque",
    "Controller",
    "InvalidGainError",
    "InvalidInputError",
    "ModelError",
    "NFTSMCTerms",
    "NftsmcError",
    "NonFiniteInputError",
    "NumericalError",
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
    "nonlinear_effects",
    "paper_urdf",
    "sig",
    "sign_j",
]
