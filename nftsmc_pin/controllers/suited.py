"""How a law built without gains gets gains suited to its robot.

``NFTSMC(model)``, ``SMC(model)`` and ``TSMC(model)``, given no gain at all, take the gains
the robust design gives for that model (:mod:`nftsmc_pin.robust.defaults`: a design with a
stated default budget at dt = 1 ms, remembered per model content). Given some gains, a law
takes the others from its fixed defaults (``FIXED_GAINS``, the paper's 2-link values), as
before; given all, it takes them as they are. ``controller.gains_source`` says which.

The design lives above the laws (it simulates them), so the package installs its rule here
when it loads (:func:`install`); until then, or where the design cannot give gains (a model
with continuous joints, a law without design rules, a budget no gain dominates), the fixed
defaults are used and a :class:`~nftsmc_pin.exceptions.DefaultGainsWarning` says why.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

from ..exceptions import DefaultGainsWarning, NftsmcError


class _Default:
    """The default of every gain argument: "not given" (``None`` is a value for some gains)."""

    def __repr__(self) -> str:
        return "default"

    def __reduce__(self):
        return "DEFAULT"


#: The value of a gain argument that was not given.
DEFAULT = _Default()

#: The rule ``rule(model, law_name) -> gains`` (installed by the package), or None.
_RULE: list[Callable | None] = [None]

#: Where a controller's gains came from (``controller.gains_source``).
GIVEN, PARTLY_GIVEN, DESIGNED, FIXED = ("given", "given, the others fixed defaults",
                                       "designed for this robot", "fixed defaults")


def install(rule: Callable | None) -> None:
    """Set the rule that gives a law's gains on a model (None: the fixed defaults only)."""
    _RULE[0] = rule


def choose(law, given: dict) -> tuple[dict, str]:
    """The gains ``law`` (a controller being built) uses, and where they came from.

    Args:
        law: the controller under construction (its ``model``, ``key``, ``FIXED_GAINS``).
        given: every gain argument, :data:`DEFAULT` where not given.
    """
    fixed = type(law).FIXED_GAINS
    missing = [name for name, value in given.items() if value is DEFAULT]
    if not missing:
        return dict(given), GIVEN
    if len(missing) < len(given):
        return {k: fixed[k] if v is DEFAULT else v for k, v in given.items()}, PARTLY_GIVEN
    rule = _RULE[0]
    if rule is None or not getattr(type(law), "DESIGNED", False):
        return dict(fixed), FIXED
    try:
        suited = rule(law.model, law.key)
    except NftsmcError as exc:
        warnings.warn(f"{law.name}: no gains designed for {law.model.name} ({exc}); using the "
                      "fixed defaults (the paper's 2-link gains): give gains, or design them "
                      "with nftsmc_pin.design", DefaultGainsWarning, stacklevel=4)
        return dict(fixed), FIXED
    return {name: suited.get(name, fixed[name]) for name in given}, DESIGNED
