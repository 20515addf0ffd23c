"""Torque controllers: the paper's NFTSMC, its SMC and TSMC baselines, computed torque.

* one law a file (:mod:`.nftsmc`, :mod:`.smc`, :mod:`.tsmc`, :mod:`.computed_torque`): its
  class and defaults, its sliding surface, its compiled law for one joint, its kernel id;
* :mod:`.registry`: the one list of laws, and laws of your own by class or ``module:Class``;
* :mod:`.base`: :class:`Controller`, what the compiled laws share (checks, RNEA, copies);
* :mod:`.kernels`, :mod:`.layout`: the compiled machinery; :mod:`.signs`: sign_j.
"""

from .base import Controller
from .computed_torque import ComputedTorque
from .nftsmc import NFTSMC, NFTSMCTerms
from .registry import LAWS, law_class, law_names, register_law
from .smc import SMC
from .tsmc import TSMC

__all__ = ["LAWS", "NFTSMC", "SMC", "TSMC", "ComputedTorque", "Controller", "NFTSMCTerms",
           "law_class", "law_names", "register_law"]
