"""Robust design: gains from an uncertainty budget, the guarantee they carry, and its check.

* :class:`Uncertainty`: the budget (mass, payload, friction, external torque) and region;
* :func:`design`: the gains of NFTSMC, SMC or TSMC and their :class:`Guarantee`;
* :meth:`Design.verify`: a Monte Carlo of plants inside the budget against the guarantee.

See docs/design.md for the theory and its limits.
"""

from .bound import DeltaBound, compute_bound
from .budget import BudgetError, Uncertainty
from .designer import default_reference, design
from .guarantee import Design, Guarantee
from .verify import VerifyReport, verify

__all__ = ["BudgetError", "DeltaBound", "Design", "Guarantee", "Uncertainty", "VerifyReport",
           "compute_bound", "default_reference", "design", "verify"]
