"""``nftsmc-pin compare``: several laws on one scenario, each with its own gains, overlaid.

Every law of ``--controllers`` runs the same scenario (``simulate``'s options, or a TOML
scenario file) with its own gains: its defaults for the robot, a design's
(``--gains-from LAW=DESIGN_JSON``), or given (``--gain LAW:NAME=VALUE``, which wins over the
design's). The runs are drawn overlaid (:func:`write_figures`: joint angles, errors,
torques, sliding variables and phase portraits) and compared in one
table (:func:`comparison_rows`: IAE [rad s], effort [N² m² s], peak torque [N m], torque
variation [N m/s] and convergence time [s] per joint and summed), written as ``table.csv``
and printed (``--json``: one JSON object). ``nftsmc-pin paper`` writes its figures with
:func:`write_figures` too.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..checks import jsonable
from ..controllers.registry import law_class, law_label, registered_name
from ..exceptions import InvalidInputError, SimulationDivergedError
from ..files import written_whole
from ..sim.metrics import metrics
from ..study.scenario import Scenario
from . import view
from .design import gains_from, read_design
from .options import add_plant_engine, add_run_outputs, key_values, law_help
from .output import (
    Progress,
    check_viewer_outputs,
    diverged,
    html_path,
    output_file,
    output_folder,
    write_json,
    written_line,
)
from .simulate import add_scenario_options, file_values_of, scenario_values

#: The laws compared when ``--controllers`` is not given.
DEFAULT_LAWS = ("nftsmc", "smc", "tsmc")

def _largest(values) -> float:
    """The largest of a metric's joint values; NaN if any is NaN (never a number instead)."""
    return float(np.max(values))  # np.max propagates NaN, whatever the order


def _total(values) -> float:
    """The sum of a metric's joint values; NaN if any is NaN."""
    return float(np.sum(values))


#: The table's metrics: (column, its header with the unit, how the joints add up). A NaN
#: joint value makes the "all joints" value NaN (None in JSON, empty in CSV, printed "n/a");
#: a convergence time of +inf (a joint that never converged) is printed "not reached".
COLUMNS = (("iae", "IAE [rad s]", _total), ("effort", "effort [N^2 m^2 s]", _total),
           ("peak_torque", "peak |tau| [N m]", _largest),
           ("torque_variation", "TV [N m/s]", _total),
           ("convergence_time", "converged from [s]", _largest))


def add(commands) -> None:
    """Register ``compare`` on the subcommands of ``nftsmc-pin``."""
    compare = commands.add_parser(
        "compare", help="run several laws on one scenario, each with its own gains, overlaid",
        description="Every law of --controllers runs the same scenario (simulate's options "
                    "and/or a TOML scenario, options win), each with its own gains: its "
                    "defaults for the robot, a design's (--gains-from LAW=DESIGN_JSON) or "
                    "given (--gain LAW:NAME=VALUE, which wins over the design's). Writes the "
                    "runs overlaid (joint angles, errors, torques, sliding variables, phase "
                    "portraits), one table (table.csv, printed) and "
                    "each run's data.")
    add_scenario_options(compare, _add_law_options)
    add_plant_engine(compare, None)
    add_run_outputs(compare, "results/compare", "the runs",
                    " (FILE_<law>.html each, with several laws)")
    compare.set_defaults(handler=run)


def _add_law_options(compare) -> None:
    """``compare``'s laws: --controllers, --gain LAW:NAME=VALUE, --gains-from LAW=FILE."""
    compare.add_argument("--controllers", nargs="+", metavar="LAW", default=list(DEFAULT_LAWS),
                         help=law_help("the laws to compare") + " (default: nftsmc smc tsmc)")
    compare.add_argument("--gain", action="append", default=[], metavar="LAW:NAME=VALUE",
                         help="one law's gain, as in paper: e.g. --gain nftsmc:K=0.5 --gain "
                              "SMC:lam=5,4 (LAW in any case; LAW.NAME=VALUE too; repeatable; "
                              "the others: the law's defaults for the robot)")
    compare.add_argument("--gains-from", action="append", default=[], metavar="LAW=DESIGN_JSON",
                         help="one law's gains from a design (nftsmc-pin design --out), "
                              "retouched by its --gain (which wins here, unlike simulate's "
                              "--gains-from); the scenario stays this command's (repeatable)")


def run(args: argparse.Namespace) -> int:
    """Run every law on the scenario; print the table; write the data, table and figures."""
    scenarios = law_scenarios(args)
    first = next(iter(scenarios.values()))
    nominal = first.nominal_model()
    check_laws(scenarios, nominal)  # every law's gains, before --out or any run
    out = output_folder(args.out, overwrite=args.overwrite)
    html = ([] if args.html is None else
            [output_file(str(html_path(args.html, name, len(scenarios))), "--html", args.html,
                         overwrite=args.overwrite) for name in scenarios])
    check_viewer_outputs(args, html)
    progress = Progress(enabled=not args.quiet)
    results = {}
    for name, scenario in scenarios.items():
        try:
            results[name] = scenario.run(progress=lambda k, n, name=name: progress(name, k, n),
                                         nominal=nominal)
        except SimulationDivergedError as exc:
            raise diverged(exc, out, f"{name.lower()}_diverged") from exc
    measured = {name: metrics(r) for name, r in results.items()}
    rows = comparison_rows(results, measured)
    summary = jsonable({"scenario": _scenario_line(first), "controllers": {
        name: {"gains": r.settings["gains"], "gains_source": r.settings.get("gains_source"),
               "metrics": measured[name].to_dict()} for name, r in results.items()},
        "table": rows})
    written = [write_json(out / "summary.json", summary), write_rows(out / "table.csv", rows)]
    written += [r.save(out / f"{name.lower()}.npz") for name, r in results.items()]
    if not args.no_figures:
        written += write_figures(results, out)
    if html:
        from ..viz.html import export_html

        for path, result in zip(html, results.values(), strict=True):
            written.append(export_html(result, path, first.urdf, lock_joints=first.lock_joints))
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"{', '.join(results)} on {Path(first.urdf).name}: {_scenario_line(first)}")
        print(format_rows(rows))
        print(written_line(out, written))
    if args.meshcat:
        view.replay_live(results, first.urdf, first.lock_joints)
    return 0


def law_scenarios(args: argparse.Namespace) -> dict[str, Scenario]:
    """One scenario per law of ``--controllers``, by the law's name: the same but the law.

    Each law's values are ``simulate``'s (:func:`~nftsmc_pin.cli.simulate.scenario_values`)
    with the law and its ``--gain`` pairs. A ``--scenario`` file is read once; its
    ``[gains]`` go to the law it names only (the others start from their defaults; one line
    on stderr says so). A law with ``--gains-from`` takes the design's gains, then its
    ``--gain`` pairs (here a given gain wins over the design's, since a design gives one
    law of several its gains and ``--gain`` retouches one; in ``simulate``, whose
    ``--gains-from`` runs a design as it was designed, the design's gains win), and runs
    this scenario, not the design's (one line on stderr says what differs).

    Raises:
        InvalidInputError: an unknown or repeated law, a malformed or unclaimed option.
    """
    per_law = _law_options(args)
    read = file_values_of(args.scenario, args.quiet, "compare") if args.scenario else {}
    named = _file_law(read)
    if read.get("gains") and not args.quiet and any(
            law_label(law) != named for law in per_law):
        print(f"nftsmc-pin compare: --scenario {args.scenario}: its [gains] are "
              f"{read.get('controller')}'s; the other laws run with their defaults",
              file=sys.stderr)
    scenarios = {}
    for law, (pairs, design) in per_law.items():
        own = read if law_label(law) == named else {**read, "gains": {}}
        values = scenario_values(argparse.Namespace(
            **{**vars(args), "controller": law, "gain": pairs, "gains_from": None}),
            "compare", own)
        if design is not None:
            found = read_design(design)
            if law_label(found["controller"]) != law_label(law):
                raise InvalidInputError(f"--gains-from {law}={design}: the design is for "
                                        f"{found['controller']}, not {law}")
            values = dict(vars(Scenario.from_dict(values)))  # every key: the scenario stays
            values = gains_from(design, values, None, set(values) - {"controller", "gains"})
            values["gains"] = {**values["gains"], **key_values(pairs, "--gain")}
        scenarios[_name(law)] = Scenario.from_dict(values)
    return scenarios


def _file_law(values: dict) -> str | None:
    """The law a scenario file's values name (its label), or None (no file)."""
    if not values.get("controller"):
        return None
    try:
        return law_label(values["controller"])
    except InvalidInputError:
        return None


def check_laws(scenarios: dict[str, Scenario], nominal) -> None:
    """Build every law once on the nominal model: a bad gain's shape or value, before any run.

    Raises:
        InvalidInputError: a law's gains do not fit the robot (named by the law).
    """
    for scenario in scenarios.values():
        scenario.make_controller(nominal)


def _name(law: str) -> str:
    """A law's name in figures and tables: its class's ``name`` (NFTSMC), else its label."""
    return str(getattr(law_class(law), "name", None) or law_label(law))


def canonical_law(law: str) -> str:
    """A law named in any case or by its class name (``SMC``), as the registry names it.

    ``--controllers`` and ``--gain`` take ``smc``, ``SMC`` or ``Smc`` alike; a
    ``module:Class`` is returned as is.
    """
    return registered_name(law) or law


def split_gain(item: str, option: str = "--gain") -> tuple[str, str, str]:
    """``LAW:NAME=VALUE`` (``paper``'s form) or ``LAW.NAME=VALUE``: (LAW, NAME, VALUE).

    The law ends at the last ``:`` or ``.`` before ``=`` (a gain's name has neither), so
    ``mypkg.laws:MyLaw:K=1`` names the law ``mypkg.laws:MyLaw``.

    Raises:
        InvalidInputError: another form.
    """
    left, equals, value = item.partition("=")
    cut = max(left.rfind(":"), left.rfind("."))
    law, name = left[:cut], left[cut + 1:]
    if not (equals and cut > 0 and name):
        raise InvalidInputError(f"{option} takes LAW:NAME=VALUE, e.g. nftsmc:K=0.5 (or "
                                f"LAW.NAME=VALUE); got {item!r}")
    return law, name, value


def _law_options(args: argparse.Namespace) -> dict[str, tuple[list[str], str | None]]:
    """Per law of ``--controllers``: its ``--gain`` NAME=VALUE pairs and its design file."""
    laws = [canonical_law(law) for law in args.controllers]
    names = [_name(law) for law in laws]  # an unknown law: one line, before any work
    if len(set(names)) != len(names):
        raise InvalidInputError(f"--controllers names a law twice: {' '.join(laws)}")
    pairs: dict[str, list[str]] = {law: [] for law in laws}
    designs: dict[str, str | None] = dict.fromkeys(laws)
    for item in args.gain:
        law, name, value = split_gain(item)
        pairs[_claimed(law, laws, "--gain", item)].append(f"{name}={value}")
    for item in args.gains_from:
        law, equals, path = item.partition("=")
        if not (equals and path):
            raise InvalidInputError(f"--gains-from takes LAW=DESIGN_JSON; got {item!r}")
        law = _claimed(law, laws, "--gains-from", item)
        if designs[law] is not None:
            raise InvalidInputError(f"--gains-from gives {law} two designs")
        designs[law] = path
    return {law: (pairs[law], designs[law]) for law in laws}


def _claimed(law: str, laws: list[str], option: str, item: str) -> str:
    """The law of ``--controllers`` an option's LAW names (any case, or the law's name)."""
    for candidate in laws:
        if law.lower() in (candidate.lower(), _name(candidate).lower()):
            return candidate
    raise InvalidInputError(f"{option} {item}: {law!r} is not one of --controllers "
                            f"({' '.join(laws)})")


def _scenario_line(scenario: Scenario) -> str:
    """The run in a few words: duration, dt."""
    return f"{scenario.duration:g} s at dt = {scenario.dt:g} s, one scenario for every law"


def comparison_rows(results: dict, measured: dict | None = None) -> list[dict]:
    """The table: per law, a row per joint (the URDF's names) and their sum (or maximum).

    ``measured``: the runs' :class:`~nftsmc_pin.sim.metrics.Metrics` by name, when already
    computed (else computed here).

    Each row: ``controller``, ``joint`` and the metrics of :data:`COLUMNS`
    (:mod:`nftsmc_pin.sim.metrics`; converged: |e| below the metrics' tolerance, 1e-3 rad,
    from then on); the last row of a law, ``joint = "all joints"``, adds
    IAE, effort and torque variation over the joints and takes the largest peak torque and
    convergence time (None: some joint never converged).
    """
    rows = []
    for name, result in results.items():
        m = metrics(result) if measured is None else measured[name]
        for j, joint in enumerate(result.dof_names):
            rows.append({"controller": name, "joint": joint,
                         **{key: float(getattr(m, key)[j]) for key, _, _ in COLUMNS}})
        total = {key: float(combine(getattr(m, key))) for key, _, combine in COLUMNS}
        rows.append({"controller": name, "joint": "all joints", **total})
    return [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
             for k, v in row.items()} for row in rows]


def write_rows(path: Path, rows: list[dict]) -> Path:
    """The table as CSV, its headers with units; written whole."""
    with written_whole(path, encoding="utf-8", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["controller", "joint", *(header for _, header, _ in COLUMNS)])
        for row in rows:
            writer.writerow([row["controller"], row["joint"],
                             *("" if row[key] is None else row[key] for key, _, _ in COLUMNS)])
    return path


def format_rows(rows: list[dict]) -> str:
    """The table as aligned text, four significant digits.

    A missing value is "not reached" as a convergence time (never converged), else "n/a"
    (a NaN metric).
    """
    header = ("controller", "joint", *(h for _, h, _ in COLUMNS))
    lines = [[row["controller"], row["joint"],
              *(("not reached" if key == "convergence_time" else "n/a") if row[key] is None
                else f"{row[key]:.4g}"
                for key, _, _ in COLUMNS)] for row in rows]
    widths = [max(len(r[c]) for r in [header, *lines]) for c in range(len(header))]
    return "\n".join(
        "  ".join([r[0].ljust(widths[0]), r[1].ljust(widths[1])]
                  + [v.rjust(w) for v, w in zip(r[2:], widths[2:], strict=True)]).rstrip()
        for r in [header, *lines])


def write_figures(results: dict, out: Path) -> list[Path]:
    """The overlaid figures of ``results`` in ``out``: what was written.

    The paper's four (:func:`~nftsmc_pin.viz.plots.run_figures`) and the phase portraits
    (``fig5_phase_portraits.png``). (:func:`~nftsmc_pin.viz.plots.comparison` draws errors,
    torques and phase portraits in one figure, from Python.)
    """
    from ..viz import plots  # matplotlib: only when drawing

    return [out / file for file in plots.run_figures(results, out, phase_portraits=True)]
