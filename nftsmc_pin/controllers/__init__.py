"""Torque controllers: the paper's NFTSMC, its SMC and TSMC baselines, computed torque."""

from .base import Controller
from .computed_torque import ComputedTorque
from .nftsmc import NFTSMC, NFTSMCTerms
from .smc import SMC
from .tsmc import TSMC

__all__ = ["NFTSMC", "SMC", "TSMC", "ComputedTorque", "Controller", "NFTSMCTerms"]
