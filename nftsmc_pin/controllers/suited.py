"""How a law built without gains gets gains suited to its robot.

``NFTSMC(model)``, ``SMC(model)`` and ``TSMC(model)``, given no gain at all, take the gains
the robust design gives for that model (:mod:`nftsmc_pin.robust.defaults`: a design with a
stated default budget at dt = 1 ms, remembered per model content). Given some gains, a law
takes the others from its fixed defaults (``FIXED_GAINS``, the paper's 2-link values), as
before; given all, it takes them as they are. ``controller.gains_source`` says which.

The design lives above the laws (it simulates them), so the package installs its rule here
when it loads (:func:`install`). A law without design rules (computed torque, a law of your
own) keeps its fixed defaults; where the design cannot give gains (a model with a spherical
joint, a budget no gain dominates within the effort limits) the fixed defaults are used and
a :class:`~nftsmc_pin.exceptions.DefaultGainsWarning` says why. The gains are designed for
dt = 1 ms (:data:`DT`); a scenario, a study and the command line design them for their own
dt (:func:`designed`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from ..exceptions import DefaultGainsWarning, NftsmcError


class _Default:
    """The default of every gain argument: "not given" (``None`` is a value for some gains)."""

    def __repr__(self) -> str:
        return "default"

    def __reduce__(self):
        return "DEFAULT"


#: The value of a gain argument that was not given.
DEFAULT = _Default()

#: The rule of :func:`install` (installed by the package when it loads), or None.
_RULE: list[Callable | None] = [None]

#: Where a controller's gains came from (``controller.gains_source``).
GIVEN, PARTLY_GIVEN, DESIGNED, FIXED = ("given", "given, the others fixed defaults",
                                       "designed for this robot", "fixed defaults")


def install(rule: Callable | None) -> None:
    """Set ``rule(model, law_name, dt, joint_dynamics, conditions) -> (gains, note)``.

    ``note``: None, or one line the law being built says with a ``DefaultGainsWarning``.
    None as the rule: the fixed defaults.
    """
    _RULE[0] = rule


#: The control period the gains of a law built without any are designed for [s].
DT = 1e-3


def designed(model, cls, dt: float = DT, joint_dynamics: bool = True,
             owner: str | None = None, conditions: dict | None = None) -> dict | None:
    """The gains the rule gives ``cls`` on ``model`` at ``dt``, or None (then said once).

    ``conditions``: what a study varies (its scenario's plant, disturbance, friction, initial
    error, reference and its sampled ranges), read as the design's budget; None: the default
    budget. None is returned when no rule is installed, the law has no design rules, or the
    design fails: then a :class:`~nftsmc_pin.exceptions.DefaultGainsWarning` names the reason.
    """
    rule = _RULE[0]
    if rule is None or not getattr(cls, "DESIGNED", False):
        return None
    try:
        gains, note = rule(model, cls.key, dt, joint_dynamics, conditions)
    except (NftsmcError, np.linalg.LinAlgError) as exc:
        warnings.warn(f"{owner or cls.__name__}: no gains designed for {model.name} ({exc}); "
                      "using the fixed defaults (the paper's 2-link gains): give gains, or "
                      "design them with nftsmc_pin.design", DefaultGainsWarning, stacklevel=5)
        return None
    if note is not None:  # the rule's word on its gains, at the line that built the law
        warnings.warn(f"{owner or cls.__name__}: {note}", DefaultGainsWarning, stacklevel=5)
    return gains


def choose(law, given: dict) -> tuple[dict, str]:
    """The gains ``law`` (a controller being built) uses, and where they came from.

    Args:
        law: the controller under construction (its ``model``, ``key``, ``FIXED_GAINS``,
            ``joint_dynamics``).
        given: every gain argument, :data:`DEFAULT` where not given. A law's
            ``OPTIONAL_GAINS`` (NFTSMC's boundary layer) left out of an otherwise full set
            take their fixed defaults, and the gains count as given; given alone, the
            others are designed for the robot (``"designed for this robot, phi given"``).
    """
    fixed = type(law).FIXED_GAINS
    missing = [name for name, value in given.items() if value is DEFAULT]
    optional = getattr(type(law), "OPTIONAL_GAINS", ())
    chosen = [name for name in given if name not in missing]
    if all(name in optional for name in missing) and chosen:
        return {k: fixed[k] if v is DEFAULT else v for k, v in given.items()}, GIVEN
    if chosen and not all(name in optional for name in chosen):
        return {k: fixed[k] if v is DEFAULT else v for k, v in given.items()}, PARTLY_GIVEN
    suited = designed(law.model, type(law), DT, law.joint_dynamics, law.name)
    if suited is None:
        return ({k: fixed[k] if v is DEFAULT else v for k, v in given.items()},
                FIXED if not chosen else PARTLY_GIVEN)
    gains = {name: suited.get(name, fixed[name]) if given[name] is DEFAULT else given[name]
             for name in given}
    return gains, DESIGNED if not chosen else f"{DESIGNED}, {', '.join(chosen)} given"
