"""The one list of control laws, and how a law given by name, class or import path is found.

The command line's choices, the scenarios' and studies' names, the paper's rerun and the
robust design take their laws from here. A law is named in one of three ways:

* a registered name: ``"nftsmc"``, ``"smc"``, ``"tsmc"``, ``"computed_torque"`` (the
  library's, :data:`LAWS`), or a name given to :func:`register_law`;
* a class: any class built as ``Law(model, **gains)`` with a method
  ``compute(q, v, q_ref, v_ref, a_ref) -> tau`` (subclassing
  :class:`~nftsmc_pin.controllers.base.Controller` is not required);
* an import path ``"module:Class"`` (``"mylaws:PDLaw"``), the module importable from the
  current folder or ``PYTHONPATH``: what a study stores, so that worker processes and
  Dask workers import the law by its module.

A law's *label*, the name its rows carry in a study's table, is its registered name, else
its ``name`` attribute, else its class name. Built without gains, the library's sliding-mode
laws take gains designed for their robot (:mod:`.suited`); a law's fixed defaults
(:func:`default_gains`) fill the gains not given among others.

The library's laws are compiled (:mod:`.kernels`): importing this module binds the kernels
to :class:`~nftsmc_pin.controllers.base.Controller`.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from collections.abc import Mapping

from ..exceptions import InvalidInputError, NftsmcError
from . import kernels, suited
from .base import Controller
from .computed_torque import ComputedTorque
from .nftsmc import NFTSMC
from .smc import SMC
from .tsmc import TSMC

Controller._kernels = kernels  # the compiled laws, for every Controller (see its docstring)

#: The registered laws by name: the library's, then those of :func:`register_law`.
LAWS: dict[str, type] = {cls.key: cls for cls in (NFTSMC, SMC, TSMC, ComputedTorque)}

#: The library's own laws (compiled, batchable), by name.
LIBRARY_LAWS = tuple(LAWS)

#: The library's name of each of its laws' classes (fixed: :func:`register_law` never
#: gives their names to another class).
_LIBRARY_NAME = {cls: name for name, cls in LAWS.items()}


def law_names() -> tuple[str, ...]:
    """The registered laws' names, the library's first."""
    return tuple(LAWS)


def register_law(cls: type, name: str | None = None) -> type:
    """Give a law of your own a name, usable wherever the library's names are (this process).

    Args:
        cls: the law's class (see the module docstring).
        name: its name; by default its ``name`` attribute or class name, lower-cased.

    Returns:
        ``cls``, so that this can decorate a class.

    Raises:
        InvalidInputError: ``cls`` is not a law, or the name is taken by another law.
    """
    check_law_class(cls, "register_law")
    name = (getattr(cls, "name", None) or cls.__name__).lower() if name is None else name
    if not isinstance(name, str) or not name or ":" in name:
        raise InvalidInputError(f"register_law: the name must be a non-empty string without "
                                f"':'; got {name!r}")
    if LAWS.get(name, cls) is not cls:
        raise InvalidInputError(f"register_law: the name {name!r} is taken by "
                                f"{LAWS[name].__qualname__}")
    LAWS[name] = cls
    return cls


def check_law_class(cls, owner: str) -> None:
    """Refuse what is not a law class: a class whose instances have a ``compute`` method.

    Raises:
        InvalidInputError: naming what was given.
    """
    if not inspect.isclass(cls):
        raise InvalidInputError(f"{owner}: a law is a class built as Law(model, **gains); got "
                                f"{cls!r} ({type(cls).__name__})")
    if not callable(getattr(cls, "compute", None)):
        raise InvalidInputError(f"{owner}: the class {cls.__module__}.{cls.__qualname__} has no "
                                "method compute(q, v, q_ref, v_ref, a_ref)")


def law_class(law, owner: str = "controller") -> type:
    """The class of ``law``: a registered name, a class, or ``"module:Class"``.

    Raises:
        InvalidInputError: an unknown name, a module that cannot be imported, a missing
            class, or a class without ``compute``; the message says which.
    """
    if inspect.isclass(law):
        check_law_class(law, owner)
        return law
    if not isinstance(law, str):
        raise InvalidInputError(f"{owner}: a law is a name ({', '.join(LAWS)}), a class or "
                                f"'module:Class'; got {law!r} ({type(law).__name__})")
    if law in LAWS:
        return LAWS[law]
    if ":" not in law:
        raise InvalidInputError(f"unknown controller {law!r}; choose from {', '.join(LAWS)}, or "
                                "give a law of your own as module:Class")
    return _imported(law, owner)


def imported(spec: str, owner: str, form: str = "module:Class"):
    """The object ``module:Qualified.name`` names (a user's law or robot adapter).

    Raises:
        InvalidInputError: ``spec`` is not ``module:name`` (``form``: what to give instead),
            the module cannot be imported, or it has no such name; each message starts with
            ``owner``.
    """
    module_name, _, qualname = spec.partition(":")
    if not module_name or not qualname:
        raise InvalidInputError(f"{owner}: {spec!r} is not {form}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InvalidInputError(f"{owner}: cannot import the module {module_name!r} of "
                                f"{spec!r} ({exc}); is it in the current folder or on "
                                "PYTHONPATH?") from None
    target = module
    for part in qualname.split("."):
        target = getattr(target, part, None)
        if target is None:
            raise InvalidInputError(f"{owner}: the module {module_name!r} has no class "
                                    f"{qualname!r}")
    return target


def _imported(spec: str, owner: str) -> type:
    target = imported(spec, owner)
    check_law_class(target, owner)
    return target


def law_spec(law) -> str:
    """What a scenario stores for ``law``: the library's name for it, or ``"module:Class"``.

    A law named by :func:`register_law` is stored by its import path: worker processes
    and Dask workers know only the library's names.

    Raises:
        InvalidInputError: as :func:`law_class`; a class that cannot be found again by
            its module (defined inside a function).
    """
    cls = law_class(law)
    name = _LIBRARY_NAME.get(cls)  # a name every process knows (not one of register_law)
    if name is not None:
        return name
    if "<locals>" in cls.__qualname__:
        raise InvalidInputError(f"the law {cls.__qualname__} is defined inside a function: "
                                "define it at the top level of a module, so that a study's "
                                "workers can import it")
    return f"{cls.__module__}:{cls.__qualname__}"


def same_law(a, b) -> bool:
    """Whether two laws (names, classes, ``"module:Class"``) are the same law.

    A law that cannot be found (an unknown name, a module that does not import) is the same
    as none.
    """
    try:
        return law_spec(a) == law_spec(b)
    except InvalidInputError:
        return False


def law_label(law) -> str:
    """The name a law's rows carry: its registered name, its ``name``, or its class name."""
    if isinstance(law, str) and law in LAWS:
        return law
    cls = law_class(law)
    for name, registered in LAWS.items():
        if registered is cls:
            return name
    label = getattr(cls, "name", None)
    return label if isinstance(label, str) and label else cls.__name__


def registered_name(law: str) -> str | None:
    """The registered name of a law named by that name or by its class's ``name``, in any case.

    ``"smc"``, ``"SMC"`` and ``"Smc"`` all give ``"smc"``; ``"computed_torque"`` and
    ``"ComputedTorque"`` give ``"computed_torque"``. None: no registered law is so named.
    """
    lowered = str(law).lower()
    for name, cls in LAWS.items():
        if lowered in (name.lower(), str(getattr(cls, "name", name)).lower()):
            return name
    return None


def display_name(law: str) -> str:
    """A law's name in figures and tables: its class's ``name`` (``NFTSMC`` for ``nftsmc``).

    A name no registered law answers to (:func:`registered_name`) is returned as it is.
    """
    name = registered_name(law)
    return str(law) if name is None else str(getattr(LAWS[name], "name", None) or name)


def is_library_law(law) -> bool:
    """Whether ``law`` is one of the library's compiled laws (the batched engine runs those)."""
    try:
        return law_class(law) in _LIBRARY_NAME
    except InvalidInputError:
        return False


def gain_names(cls) -> list[str]:
    """The gains a law takes: its constructor's keyword arguments but the model.

    ``joint_dynamics`` (a choice of the law's model, not a gain) is left out. A constructor
    that takes ``**kwargs`` accepts any name: the list then ends with ``"**"``.
    """
    names = []
    for name, parameter in inspect.signature(cls).parameters.items():
        if (name in ("model", "joint_dynamics")
                or parameter.kind is inspect.Parameter.VAR_POSITIONAL):
            continue
        names.append("**" if parameter.kind is inspect.Parameter.VAR_KEYWORD else name)
    return names


def default_gains(cls) -> dict:
    """A law's fixed default gains: its ``FIXED_GAINS``, else its constructor's defaults.

    The library's laws built with no gain at all take gains designed for their robot
    instead (:mod:`.suited`); these are what they use for gains not given among others.
    """
    fixed = getattr(cls, "FIXED_GAINS", None)
    if fixed:
        return dict(fixed)
    return {name: parameter.default for name, parameter in inspect.signature(cls).parameters.items()
            if name != "model" and parameter.default is not inspect.Parameter.empty
            and parameter.kind is not inspect.Parameter.VAR_KEYWORD}


def check_gain_names(cls, gains: Mapping, owner: str = "") -> None:
    """Refuse gains the law does not take, naming the ones it does.

    Raises:
        InvalidInputError: an unknown gain.
    """
    known = gain_names(cls)
    if "**" in known:
        return
    unknown = sorted(set(gains) - set(known))
    if unknown:
        where = f"{owner}: " if owner else ""
        raise InvalidInputError(f"{where}unknown gain(s) {unknown} for {cls.__name__}; its "
                                f"gains: {', '.join(known)}")


def make_controller(law, model, gains: Mapping | None = None, dt: float | None = None):
    """``law`` built on ``model`` with ``gains`` (its defaults for the others).

    With no gains, a library law takes gains designed for ``model`` (:mod:`.suited`), at the
    control period ``dt`` [s] when given (else 1 ms).

    Raises:
        InvalidInputError: as :func:`law_class` and :func:`check_gain_names`, or a law of
            your own whose constructor raises an error that is not the library's (its
            message kept, its error chained).
    """
    cls = law_class(law)
    gains = dict(gains or {})
    check_gain_names(cls, gains)
    if is_library_law(cls):
        if not gains and dt is not None and dt != suited.DT:
            found = suited.designed(model, cls, dt)
            if found is not None:
                controller = cls(model, **found)
                controller.gains_source = suited.DESIGNED
                return controller
        return cls(model, **gains)
    try:
        return cls(model, **gains)
    except NftsmcError:
        raise
    except Exception as exc:
        raise InvalidInputError(f"{cls.__name__}(model, **gains) raised {type(exc).__name__}: "
                                f"{exc}") from exc


def importable_from_here() -> None:
    """Let ``module:Class`` laws come from the current folder (the command line's promise).

    The current folder is appended to ``sys.path`` (after everything installed, so it
    shadows nothing), once.
    """
    here = os.getcwd()
    if here not in sys.path and "" not in sys.path:
        sys.path.append(here)
