"""What a robust design is: its gains, and the guarantee they carry on the budget.

:class:`Guarantee` states per joint what the gains buy (reaching, the ultimate bounds on
|s| and |e|, the sampled-data condition, the peak torque against the URDF's limits) and
what is lost; :class:`Design` holds the gains with their guarantee, builds the controller
and checks the guarantee by simulation (:meth:`Design.verify`). :func:`~.designer.design`
makes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..checks import jsonable
from ..sim.reference import Reference
from . import laws
from .bound import DeltaBound
from .budget import Uncertainty
from .verify import verify


@dataclass
class Guarantee:
    """What a design guarantees on its budget, per joint (arrays of length nv).

    Attributes:
        delta_u: Δ̄, the sampled bound on |Δu_i| over the budget and region [rad/s^2].
        delta_u_sd: Δ_eff, what the switching gain must exceed on joint i: the largest
            P_i / κ_i over the samples, where P_i bounds the part of Δu not proportional to
            joint i's own switching (sampled-data perturbation at dt included) and
            κ_i = (M⁻¹M̂)_ii the plant's gain on that switching [rad/s^2].
        switching: the switching gain the law applies (ρ+δ, or K) [rad/s^2].
        reaching: the reaching condition holds (switching gain > delta_u_sd).
        s_ultimate: the bound on |s| after ``reaching_time`` [the unit of s].
        reaching_time: when |s| <= s_ultimate is reached from the worst initial error [s].
        e_ultimate: the bound on |e| after ``e_time`` [rad].
        e_time: when |e| <= e_ultimate is reached [s].
        s_initial: the largest |s(0)| the budget's initial errors give.
        e_region, ed_region: the invariant bounds on |e| and |ė| [rad], [rad/s].
        q_low, q_high, v_bound: the state region the bound was computed on.
        sampling: the sampled-data figure (SMC, TSMC: dt K/φ; NFTSMC: Ḡ dt K) [-].
        sampling_ok: the sampled-data condition the analysis needs holds.
        peak_torque: the largest |τ_i| the law may ask on the region [N m].
        effort_limit: the URDF's limit (inf where none) [N m].
        lost: which guarantees do not hold, and why (empty: all hold).
        notes: how rigorous each part is.
    """

    delta_u: np.ndarray
    delta_u_sd: np.ndarray
    switching: np.ndarray
    reaching: np.ndarray
    s_ultimate: np.ndarray
    reaching_time: np.ndarray
    e_ultimate: np.ndarray
    e_time: np.ndarray
    s_initial: np.ndarray
    e_region: np.ndarray
    ed_region: np.ndarray
    q_low: np.ndarray
    q_high: np.ndarray
    v_bound: np.ndarray
    sampling: np.ndarray
    sampling_ok: np.ndarray
    peak_torque: np.ndarray
    effort_limit: np.ndarray
    lost: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def held(self) -> bool:
        """True when no part of the guarantee is lost."""
        return not self.lost

    def to_dict(self) -> dict:
        """The ``bound`` entry of a design's JSON."""
        return jsonable({name: getattr(self, name) for name in self.__dataclass_fields__})



@dataclass
class Design:
    """Gains designed for a budget, with their guarantee (from :func:`design`).

    Attributes:
        law: "nftsmc", "smc" or "tsmc".
        model: the nominal model the controller uses.
        budget: the :class:`~nftsmc_pin.robust.Uncertainty` designed for.
        gains: keyword arguments of the law's controller.
        guarantee: the :class:`Guarantee`.
        dt, duration: the control period and the run length verify uses [s].
        reference: the reference designed for.
        bound: the sampled :class:`~nftsmc_pin.robust.bound.DeltaBound`.
        info: how the design was computed (samples, ascent gain, spectral radius, timing).
    """

    law: str
    model: pin.Model
    budget: Uncertainty
    gains: dict
    guarantee: Guarantee
    dt: float
    duration: float
    reference: Reference
    bound: DeltaBound
    info: dict = field(default_factory=dict)

    def controller(self, torque_limit=None):
        """A new controller of the law with the designed gains, on the nominal model."""
        return laws.controller_class(self.law)(self.model, **self.gains, torque_limit=torque_limit)

    def verify(self, n: int = 200, seed: int = 0, **options):
        """Monte Carlo check of the guarantee; see :func:`nftsmc_pin.robust.verify.verify`."""
        return verify(self, n, seed, **options)

    def to_dict(self, verification=None) -> dict:
        """``{"controller", "gains", "budget", "bound", "verify", ...}`` as JSON-able data."""
        g = self.guarantee
        bound = {"delta_u": g.delta_u, "s_ultimate": g.s_ultimate,
                 "reaching_time": g.reaching_time, "e_ultimate": g.e_ultimate,
                 **{k: v for k, v in g.to_dict().items()
                    if k not in ("delta_u", "s_ultimate", "reaching_time", "e_ultimate")}}
        return jsonable({
            "controller": self.law, "gains": self.gains, "budget": self.budget.to_dict(),
            "bound": bound, "guarantee_held": g.held, "dt": self.dt, "duration": self.duration,
            "info": self.info,
            "verify": None if verification is None else verification.to_dict()})

    def summary(self) -> str:
        """A few lines for people: gains, Δ̄, s*, the bounds and what is lost."""
        g = self.guarantee

        def row(values, fmt="{:.4g}"):
            return "[" + ", ".join(fmt.format(float(x)) for x in np.atleast_1d(values)) + "]"

        lines = [f"{self.law.upper()} designed on {self.model.name} at dt = {self.dt:g} s"]
        for name, value in self.gains.items():
            if isinstance(value, np.ndarray):
                lines.append(f"  {name:<14} {row(value)}")
            else:
                lines.append(f"  {name:<14} {value}")
        lines += [f"  Δ̄ [rad/s²]     {row(g.delta_u)}",
                  f"  Δ_eff to beat  {row(g.delta_u_sd)}",
                  f"  switching gain {row(g.switching)}",
                  f"  s* (|s| bound) {row(g.s_ultimate)}",
                  f"  reaching [s]   {row(g.reaching_time)}",
                  f"  |e| bound      {row(g.e_ultimate)} after {row(g.e_time)} s",
                  f"  sampled-data   {row(g.sampling)}",
                  f"  peak |τ| [N m] {row(g.peak_torque, '{:.1f}')} "
                  f"(limits {row(g.effort_limit, '{:.0f}')})"]
        lines.append("  guarantee: " + ("holds on the budget (sampled bound; see notes)"
                                        if g.held else "LOST: " + "; ".join(g.lost)))
        return "\n".join(lines)

