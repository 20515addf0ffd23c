"""Every robot of the ``example-robot-data`` package by a short name.

example-robot-data (a dependency of nftsmc-pin) ships its robot files without a Python
loader; they sit under ``<site-packages>/cmeel.prefix/share/example-robot-data/robots``
(:func:`example_robot_data_dir`). Their meshes use ``package://example-robot-data/robots/...``
paths, resolved against that folder's grandparent ``share`` folder.

Each of its URDF files has one name, made by this rule from the file's name:

1. the file name without ``.urdf``, lower-cased, each run of characters other than letters
   and digits made one ``_``, and a trailing ``_robot`` dropped: ``ur5_robot.urdf`` is
   ``ur5``, ``ur3_joint_limited_robot.urdf`` ``ur3_joint_limited``, ``TwoDofs.urdf``
   ``twodofs``, ``b1-z1.urdf`` ``b1_z1``;
2. :data:`RENAMED` names the few files whose rule name is taken by another file or says
   the wrong thing (the two ``anymal.urdf``, the double pendulums, the empty ``ur3.urdf``);
3. two files that would still share a name (a later version of the package) are each
   named ``<package>_<name>``, the package being the file's top folder without
   ``_description``; if even that is shared, the file's whole path made a name.

:data:`ALIASES` gives a few robots a second name (example-robot-data's own loader names:
``asr_twodof``, ``solo8``, ``talos_arm``, ...). Names and aliases are unique; a name
resolves by listing the folder's URDF files (a few milliseconds, once per process), never by
loading them. :func:`robot_info` loads one robot to say whether the library's loader takes it
as it is, and its number of joints; :func:`robot_names` ``(kind="arm")`` lists the fixed-base
robots it takes.
"""

from __future__ import annotations

import contextlib
import difflib
import os
import re
import sys
import sysconfig
import threading
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..exceptions import InvalidInputError, NftsmcError, URDFNotFoundError
from .cache import file_sha256
from .loader import load_model, read_unlocked

#: Short names of a few robots and their URDF inside the ``robots`` folder (every robot has
#: a name: :func:`robot_names`).
EXAMPLE_ROBOTS = {
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
}

#: Names given by hand, where the rule's name is taken or misleading: file -> name.
RENAMED = {
    "double_pendulum_description/urdf/double_pendulum_continuous.urdf": "double_pendulum",
    "double_pendulum_description/urdf/double_pendulum.urdf": "double_pendulum_revolute",
    "ur_description/urdf/ur3.urdf": "ur3_empty",  # a <robot> with nothing in it
    "anymal_b_simple_description/robots/anymal.urdf": "anymal",
    "anymal_b_simple_description/robots/anymal-kinova.urdf": "anymal_kinova",
    "anymal_c_simple_description/urdf/anymal.urdf": "anymal_c",
}

#: Second names: alias -> name (example-robot-data's loader names, shorter spellings).
ALIASES = {
    "asr_twodof": "twodofs",
    "solo8": "solo",
    "hyq": "hyq_no_sensors",
    "hector": "quadrotor_base",
    "talos": "talos_reduced",
    "talos_arm": "talos_left_arm",
    "talos_box": "talos_reduced_box",
    "talos_full": "talos_full_v2",
    "talos_full_box": "talos_full_v2_box",
    "double_pendulum_continuous": "double_pendulum",
    "g1": "g1_29dof_rev_1_0",
    "alexander": "alexander_v1_lowerbodyonly",
}

#: Packages whose robots are not fixed to the world: what they are. Their URDFs load pinned
#: to the world by their root link (nothing in a URDF says the base is free), which is not
#: the robot; example-robot-data's own loader gives them a free-flyer root joint.
FLOATING_PACKAGES = {
    **dict.fromkeys(("a1", "anymal_b_simple", "anymal_c_simple", "b1", "bolt", "centauro",
                     "go1", "go2", "hyq", "laikago", "quadruped", "solo"), "legged robot"),
    **dict.fromkeys(("alexander", "g1", "human", "icub", "romeo", "simple_humanoid", "talos"),
                    "humanoid"),
    **dict.fromkeys(("borinot", "hector", "hextilt", "iris"), "flying robot"),
    **dict.fromkeys(("pr2", "tiago", "tiago_pro"), "mobile base"),
}

#: Files of a floating package that are fixed-base arms.
FIXED_FILES = frozenset({"talos_data/robots/talos_left_arm.urdf"})

#: The kinds :func:`robot_names` selects.
KINDS = ("arm", "refused", "floating")

_FOUND: list[Path] = []  # the robots folder, once found
_CATALOGS: dict[str, dict[str, str]] = {}
_INFO: dict[tuple, RobotInfo] = {}
_LOCK = threading.Lock()


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of an installed example-robot-data.

    Raises:
        URDFNotFoundError: example-robot-data is not installed
            (``pip install example-robot-data``; nftsmc-pin depends on it).
    """
    if _FOUND:
        return _FOUND[0]
    tails = ("cmeel.prefix", "share", "example-robot-data", "robots")
    paths = sysconfig.get_paths()
    for folder in (paths["purelib"], paths["platlib"], *sys.path):  # a .pth's folders too
        candidate = Path(folder or ".").joinpath(*tails)
        if candidate.is_dir():
            _FOUND.append(candidate)
            return candidate
    raise URDFNotFoundError(
        "example-robot-data is not installed: pip install example-robot-data "
        "(a dependency of nftsmc-pin: reinstall it)"
    )


def _word(text: str) -> str:
    """Lower case, each run of characters other than letters and digits made one ``_``."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def rule_name(relative: str) -> str:
    """The name rule 1 gives the URDF at ``relative`` (a path inside the ``robots`` folder)."""
    return _word(Path(relative).name.removesuffix(".urdf")).removesuffix("_robot")


def package_of(relative: str) -> str:
    """The package of a robot file: its top folder without ``_description`` (or ``_data``)."""
    top = Path(relative).parts[0]
    return top.removesuffix("_description").removesuffix("_data")


def _shared(named: dict[str, str]) -> list[str]:
    counts = Counter(named.values())
    return [relative for relative, name in named.items() if counts[name] > 1]


def name_files(relatives) -> dict[str, str]:
    """The names of the URDF files at ``relatives`` (paths inside ``robots``): name -> file.

    Rules 1-3 of the module's documentation; a name rule 3 still leaves shared is replaced
    by the file's whole path made a name (``arm_data_robots_arm``).
    """
    named = {relative: RENAMED.get(relative) or rule_name(relative)
             for relative in sorted(relatives)}
    for relative in _shared(named):  # rule 3
        named[relative] = f"{_word(package_of(relative))}_{named[relative]}"
    for relative in _shared(named):
        named[relative] = _word(relative.removesuffix(".urdf"))
    return dict(sorted(((name, relative) for relative, name in named.items()),
                       key=lambda item: natural_key(item[0])))


def natural_key(name: str) -> tuple:
    """Sort key putting ur3 before ur5 before ur10."""
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name))


def catalog() -> dict[str, str]:
    """Every robot's name -> its URDF's path inside :func:`example_robot_data_dir`.

    Listed once per process (the folder's ~70 URDF files; no file is read).
    """
    root = example_robot_data_dir()
    key = str(root)
    with _LOCK:
        if key not in _CATALOGS:
            relatives = (path.relative_to(root).as_posix() for path in root.rglob("*.urdf"))
            _CATALOGS[key] = name_files(relatives)
        return _CATALOGS[key]


def aliases_of(name: str) -> tuple[str, ...]:
    """The aliases of a robot's name, sorted."""
    return tuple(sorted(alias for alias, target in ALIASES.items() if target == name))


def canonical_name(text: str) -> str | None:
    """The robot's name that ``text`` is (a name, or an alias of it), or None; cheap.

    None too when example-robot-data is missing: then no word is a robot's name.
    """
    if not isinstance(text, str):
        return None
    try:
        names = catalog()
    except URDFNotFoundError:
        return None
    if text in names:
        return text
    target = ALIASES.get(text)
    return target if target in names else None


def close_matches(name: str) -> list[str]:
    """The names and aliases that look most like ``name`` (difflib), best first."""
    known = [*catalog(), *(a for a in ALIASES if canonical_name(a) is not None)]
    return difflib.get_close_matches(name, known, n=5, cutoff=0.6)


def names_hint(name: str) -> str:
    """``(close names: ur5, ur3; every name: nftsmc-pin info --robots)`` for an unknown name."""
    close = close_matches(name)
    hint = f"close names: {', '.join(close)}; " if close else ""
    return f"({hint}every name: nftsmc-pin info --robots)"


def unknown_name_message(name: str) -> str:
    """``no robot named 'ur6' in example-robot-data (close names: ...)``."""
    return f"no robot named {name!r} in example-robot-data {names_hint(name)}"


def robot_urdf(name: str) -> Path:
    """The URDF of the robot named ``name`` (a name of :func:`robot_names` or an alias).

    Raises:
        URDFNotFoundError: no robot has that name (the message lists close names).
    """
    canonical = canonical_name(name)
    if canonical is None:
        example_robot_data_dir()  # the package missing: say so
        raise URDFNotFoundError(unknown_name_message(str(name)))
    return example_robot_data_dir() / catalog()[canonical]


def example_robot_urdf(name: str) -> Path:
    """Path of the URDF of ``name``: a robot's name, an alias, or a path inside ``robots``.

    ``name`` is a name of :func:`robot_names` (``"ur5"``), an alias (:data:`ALIASES`), or a
    path relative to the ``robots`` folder (``"ur_description/urdf/ur5_robot.urdf"``).

    Raises:
        URDFNotFoundError: the package is missing or has no such robot (the message lists
            close names and points at ``nftsmc-pin info --robots``).
    """
    if isinstance(name, str) and canonical_name(name) is None and "/" in name:
        path = example_robot_data_dir() / name
        if path.is_file():
            return path
    return robot_urdf(name)


def resolve_urdf(text: str | os.PathLike, base: str | os.PathLike | None = None) -> str:
    """A URDF argument made a path: the one resolver of the command line and scenario files.

    An existing file wins (relative to ``base``, a scenario file's folder, if given there);
    then a robot's name or alias; a word that is neither (no ``/``, no ``.``) is an error;
    anything else is returned as the path it is, for the loader to report.

    Raises:
        URDFNotFoundError: ``text`` is no file and no robot's name (one line, with close names).
    """
    text = os.fspath(text)
    if base is not None and not Path(text).is_absolute() and (Path(base) / text).exists():
        return str(Path(base) / text)
    if Path(text).exists():
        return text
    if canonical_name(text) is not None:
        return str(robot_urdf(text))
    if os.sep not in text and "/" not in text and "." not in text:
        raise URDFNotFoundError(f"URDF file not found: {text}, nor is it the name of a robot "
                                f"of example-robot-data {names_hint(text)}")
    return text


@dataclass(frozen=True)
class RobotInfo:
    """What the library makes of one robot of example-robot-data.

    Attributes:
        name: its name; ``aliases`` its other names.
        path: its URDF file.
        base: ``"fixed"`` (bolted to the world) or ``"floating"`` (walks, flies, rolls).
        what: for a floating base, what the robot is (``"legged robot"``, ``"humanoid"``,
            ``"flying robot"``, ``"mobile base"``, or a floating joint in the file).
        nv: its velocity coordinates (joints) as :func:`~nftsmc_pin.model.load_model` builds
            it, pinned by its root link, or the full model's when that refuses it; None when
            no model can be built.
        refusal: why :func:`~nftsmc_pin.model.load_model` refuses the file as it is (one
            line, without the path), or None.
    """

    name: str
    path: Path
    base: str
    what: str
    nv: int | None
    refusal: str | None
    aliases: tuple[str, ...] = ()

    @property
    def kind(self) -> str:
        """``arm`` (fixed base, loads as it is), ``refused`` (fixed base) or ``floating``."""
        if self.base == "floating":
            return "floating"
        return "arm" if self.refusal is None else "refused"

    def to_dict(self) -> dict:
        """Plain data (for JSON)."""
        return {"name": self.name, "kind": self.kind, "base": self.base, "what": self.what,
                "nv": self.nv, "path": str(self.path), "aliases": list(self.aliases),
                "refusal": self.refusal}


def floating_base(relative: str) -> str | None:
    """What a robot is when its base is not fixed (:data:`FLOATING_PACKAGES`), else None.

    ``relative`` is its URDF's path inside the ``robots`` folder; no file is read.
    """
    if relative in FIXED_FILES:
        return None
    return FLOATING_PACKAGES.get(package_of(relative))


def robot_info(name: str) -> RobotInfo:
    """Load the robot named ``name`` once per process and file content; say what it is.

    Raises:
        URDFNotFoundError: no robot has that name.
    """
    path = robot_urdf(name)
    canonical = canonical_name(name)
    key = (str(path), file_sha256(path))
    with _LOCK:
        if key in _INFO:
            return _INFO[key]
    info = _examine(canonical, path, floating_base(catalog()[canonical]))
    with _LOCK:
        _INFO[key] = info
    return info


def _examine(name: str, path: Path, what: str | None) -> RobotInfo:
    nv, refusal = None, None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a ModelWarning of one file: refusal says enough
        try:
            nv = load_model(path).nv
        except NftsmcError as exc:
            refusal = str(exc).removeprefix(f"{path}: ")
            with contextlib.suppress(NftsmcError):
                nv = read_unlocked(path)[0].nv
    if refusal is not None and "a floating or planar base" in refusal:
        what = "a floating or planar joint in the file"
    return RobotInfo(name=name, path=path, base="fixed" if what is None else "floating",
                     what=what or "", nv=nv, refusal=refusal, aliases=aliases_of(name))


def robot_table() -> list[RobotInfo]:
    """Every robot's :class:`RobotInfo`, in name order (loads each URDF once per process)."""
    return [robot_info(name) for name in catalog()]


def robot_names(kind: str | None = None) -> list[str]:
    """The robots' names (not their aliases), ur3 before ur10; of one kind if given.

    Args:
        kind: None for every robot; ``"arm"`` for the fixed-base robots the library's loader
            takes as they are (``nftsmc-pin simulate --urdf NAME`` runs them);
            ``"refused"`` for the fixed-base ones it refuses as they are (say why:
            :func:`robot_info`); ``"floating"`` for the legged, humanoid, flying and mobile
            ones. Every kind but None loads the robots (once per process).

    Raises:
        InvalidInputError: another kind.
    """
    if kind is None:
        return list(catalog())
    if kind not in KINDS:
        raise InvalidInputError(f"robot kind {kind!r}: choose from {', '.join(KINDS)} (or "
                                "None for every robot)")
    return [info.name for info in robot_table() if info.kind == kind]
