"""The option parsers every command shares: numbers, NAME=VALUE pairs, robots, laws, outputs.

Each command's module (:mod:`.info`, :mod:`.paper`, :mod:`.simulate`, ...) builds its
parser from these, so that an option means and checks the same thing everywhere.
"""

from __future__ import annotations

import argparse
import math

from ..controllers.registry import law_names
from ..exceptions import InvalidInputError
from ..model.robots import resolve_urdf

#: The help of every option that takes a URDF.
URDF_HELP = ("a URDF file, or the name of a robot of example-robot-data (ur5, ur10, panda, "
             "xarm7, z1, so100, ...: nftsmc-pin info --robots lists them)")

#: Keys whose values are integers: the sign function's order, random seeds, the number of
#: harmonics, and ``run``'s counts of periods (``--safety``, ``--fault``).
INTEGER_KEYS = {"j", "seed", "random_seed", "harmonics", "stale_periods", "overrun_periods",
                "late_every"}


def law_help(what: str) -> str:
    """The help of a ``--controller``-like option, with the registry's names."""
    return (f"{what}: {', '.join(law_names())}, or a law of your own as module:Class (a "
            "module importable from the current folder or PYTHONPATH)")


def urdf_path(text: str) -> str:
    """A URDF argument: a path, or a robot's name (``ur5``); see :data:`URDF_HELP`.

    :func:`nftsmc_pin.model.robots.resolve_urdf`, the one resolver of names.

    Raises:
        URDFNotFoundError: a word that is neither a file nor a robot's name (with close names).
    """
    return resolve_urdf(text)


def parse_values(text: str):
    """'1.5' -> 1.5; '1,2' -> [1.0, 2.0]; 'none' -> None; other words stay strings."""
    if text.lower() == "none":
        return None
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        return text
    return values[0] if len(values) == 1 else values


def key_values(pairs: list[str], option: str) -> dict:
    """``["K=0.5", "k1=5,4"]`` -> ``{"K": 0.5, "k1": [5.0, 4.0]}`` (integers kept whole).

    Raises:
        InvalidInputError: a pair without ``=``, or an integer key given a fraction.
    """
    values = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise InvalidInputError(f"{option} takes NAME=VALUE (VALUE a number or a comma "
                                    f"list); got {pair!r}")
        value = parse_values(text)
        if key in INTEGER_KEYS and value is not None:
            if not (isinstance(value, float) and value.is_integer()):
                raise InvalidInputError(f"{option} {pair}: {key} must be an integer (not "
                                        "rounded or truncated)")
            value = int(value)
        values[key] = value
    return values


def option_type(convert, accept, rule: str):
    """An argparse ``type``: ``convert(text)`` (float or int, never rounding), if ``accept(value)``.

    Its errors read "not a number: '..'" (or "not an integer") and "<rule>; got '..'".
    """
    noun = "a number" if convert is float else "an integer"

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"{rule}; got {text!r}")
        return value

    return parse


positive = option_type(float, lambda x: math.isfinite(x) and x > 0, "must be a positive number")
positive_int = option_type(int, lambda n: n >= 1, "must be an integer >= 1")
seed = option_type(int, lambda n: n >= 0, "a seed is an integer >= 0")
weight = option_type(float, lambda x: math.isfinite(x) and x >= 0,
                     "a weight is a finite number >= 0")


def add_plant_engine(parser: argparse.ArgumentParser, default: str | None) -> None:
    """The ``--plant-engine`` option: who simulates the robot (docs/mujoco.md)."""
    where = "pinocchio" if default else "the scenario's plant_engine, else pinocchio"
    parser.add_argument("--plant-engine", choices=["pinocchio", "mujoco"], default=default,
                        help="simulate the robot with our RK4 on Pinocchio or with MuJoCo "
                             f"(extra nftsmc-pin[mujoco]; default {where})")


def add_realtime(parser: argparse.ArgumentParser, scope: str) -> None:
    """``--realtime [PRIORITY]``: ask for SCHED_FIFO (``run``'s and ``bench``'s)."""
    parser.add_argument("--realtime", type=int, nargs="?", const=50, metavar="PRIORITY",
                        help=f"ask for SCHED_FIFO at PRIORITY (50 if none given) {scope}")


def add_run_outputs(parser: argparse.ArgumentParser, out: str, runs: str, html_note: str):
    """The output options shared by ``paper`` and ``simulate``."""
    parser.add_argument("--out", default=out, help=f"folder for figures and data (default {out})")
    parser.add_argument("--json", action="store_true", help="print only a JSON object on stdout")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--html", metavar="FILE",
                        help="also write the 3-D animation as one self-contained HTML file"
                             f"{html_note} (needs nftsmc-pin[viz])")
    parser.add_argument("--meshcat", action="store_true",
                        help=f"then replay {runs} live in a meshcat viewer on 127.0.0.1 until "
                             "Ctrl-C (needs nftsmc-pin[viz])")
    add_overwrite(parser, "--out (and --html)")


def add_overwrite(parser, where: str = "--out"):
    """``--overwrite``: write over a finished result; without it such an output is refused."""
    return parser.add_argument(
        "--overwrite", action="store_true",
        help=f"replace the finished result in {where} (by default a second run into an "
             "output holding one is refused: give another --out, or this)")


def add_study_engine(parser: argparse.ArgumentParser, engines, default: str, what: str) -> None:
    """``--engine``, ``--workers`` and ``--address``: where a study's runs go."""
    parser.add_argument("--engine", choices=engines, default=default, help=what)
    parser.add_argument("--workers", type=positive_int,
                        help="processes / Dask workers (default: the cores this process may use)")
    parser.add_argument("--address", help="Dask scheduler address (engine dask); default: a "
                                          "LocalCluster on this machine")


class HelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the text already gives it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or action.default is argparse.SUPPRESS or action.nargs == 0
                or not action.option_strings or action.required):
            return text
        if action.default is None:
            return f"{text} (default: none)"
        if isinstance(action.default, list):
            default = " ".join(map(str, action.default)) or "none"
        else:
            default = action.default
        return f"{text} (default {default})"


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (and exit code 2)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        """Exit with code 2 and the usage error on one line."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
