"""``nftsmc-pin tune``: a controller's gains that minimise a cost over sampled scenarios."""

from __future__ import annotations

import argparse
import json

from ..checks import jsonable
from ..exceptions import InvalidInputError
from ..study.engines import ENGINES
from .options import add_study_engine, law_help, positive_int, seed, weight
from .output import output_folder, tqdm_progress, write_json, written_line


def add(commands) -> None:
    """Register ``tune`` on the subcommands of ``nftsmc-pin``."""
    tn = commands.add_parser(
        "tune", help="tune a controller's gains over sampled scenarios",
        description="Differential evolution over --bound ranges, minimising the mean over "
                    "--scenarios samples of sum IAE + w_e sum effort + w_c sum chattering.")
    tn.add_argument("--scenario", required=True, help="study TOML file (required)")
    tn.add_argument("--controller", required=True, metavar="LAW",
                    help=law_help("the controller whose gains are tuned") + " (required)")
    tn.add_argument("--bound", action="append", required=True, metavar="NAME=LOW,HIGH",
                    help="a tuned gain and its range (repeatable; at least one)")
    tn.add_argument("--scenarios", type=positive_int, default=4,
                    help="samples the cost is averaged over (default 4)")
    tn.add_argument("--seed", type=seed, default=0,
                    help="seed of the samples and of the optimiser (default 0)")
    tn.add_argument("--maxiter", type=positive_int, default=20,
                    help="at most this many generations (default 20)")
    tn.add_argument("--popsize", type=positive_int, default=8,
                    help="population factor: popsize x tuned gains per generation (default 8)")
    tn.add_argument("--weight-effort", type=weight, default=0.0,
                    help="w_e >= 0, per N^2 m^2 s of effort (default 0)")
    tn.add_argument("--weight-chattering", type=weight, default=0.0,
                    help="w_c >= 0, per N m/s of torque variation (default 0)")
    add_study_engine(tn, ENGINES, "serial",
                     "where each generation's runs are computed (default serial)")
    tn.add_argument("--out", default="results/tune", help="output folder (default results/tune)")
    tn.add_argument("--json", action="store_true", help="print only a JSON object on stdout")
    tn.add_argument("--no-figures", action="store_true",
                    help="skip the PNG figure of the cost history")
    tn.add_argument("--quiet", action="store_true", help="no progress bar")
    tn.set_defaults(handler=run)


def bounds_of(items: list[str]) -> dict[str, tuple[float, float]]:
    """``--bound NAME=LOW,HIGH`` items as ``{NAME: (LOW, HIGH)}``.

    Raises:
        InvalidInputError: another form.
    """
    bounds = {}
    for item in items:
        name, sep, text = item.partition("=")
        parts = text.split(",")
        try:
            if not (sep and name and len(parts) == 2):
                raise ValueError(item)
            bounds[name] = (float(parts[0]), float(parts[1]))
        except ValueError:
            raise InvalidInputError(f"--bound takes NAME=LOW,HIGH; got {item!r}") from None
    return bounds


def run(args: argparse.Namespace) -> int:
    """Tune; print the starting and tuned costs; write the report and the cost's history."""
    from ..study.tuning import Cost, tune  # SciPy's optimiser: only when tuning

    bounds = bounds_of(args.bound)
    cost = Cost(iae=1.0, effort=args.weight_effort, chattering=args.weight_chattering)
    out = output_folder(args.out)
    bar = tqdm_progress("generations", args.quiet)
    if bar is not None:
        bar(0, args.maxiter)
    try:
        result = tune(args.controller, args.scenario, bounds, cost=cost,
                      n_scenarios=args.scenarios, seed=args.seed, maxiter=args.maxiter,
                      popsize=args.popsize, engine=args.engine, workers=args.workers,
                      address=args.address,
                      callback=None if bar is None else lambda g, c: bar(g, args.maxiter))
    finally:
        if bar is not None:  # differential evolution may stop before maxiter
            bar.close(stopped_early=True)
    report = {"controller": args.controller, "bounds": bounds, "gains": result.gains,
              "cost": result.cost, "baseline_gains": result.baseline_gains,
              "baseline_cost": result.baseline_cost, "history": result.history,
              "evaluations": result.evaluations, "generations": result.generations,
              "runs": result.runs, "failed_runs": result.failed_runs,
              "first_error": result.first_error, "message": result.message}
    written = [write_json(out / "tune.json", jsonable(report))]
    if not args.no_figures and result.history:
        from ..viz.plots import plot_tuning_history  # matplotlib: only when drawing

        written.append(plot_tuning_history(result.history, result.baseline_cost,
                                           out / "cost_history.png"))
    if args.json:
        print(json.dumps(jsonable(report), allow_nan=False))
    else:
        print(_summary_lines(args, bounds, result))
        print(written_line(out, written))
    return 0


def _summary_lines(args: argparse.Namespace, bounds: dict, result) -> str:
    tuned = ", ".join(f"{k} = {result.gains[k]:.4g}" for k in bounds)
    lines = [f"{args.controller}: cost J = sum IAE [rad s] + {args.weight_effort:g} sum effort "
             f"[N^2 m^2 s] + {args.weight_chattering:g} sum TV [N m/s], mean over "
             f"{args.scenarios} scenario(s)",
             f"  starting gains  J = {result.baseline_cost:.6g}",
             f"  tuned gains     J = {result.cost:.6g} with {tuned}",
             f"  {result.evaluations} evaluations over {result.generations} generation(s) "
             f"(of at most {args.maxiter}): {result.message}"]
    if result.failed_runs:
        lines.append(f"  {result.failed_runs} of {result.runs} runs failed and cost "
                     f"1e6 each; the first: {result.first_error}")
    return "\n".join(lines)
