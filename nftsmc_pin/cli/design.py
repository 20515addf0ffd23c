"""The ``design`` command: robust gains from an uncertainty budget, and ``--gains-from``.

``nftsmc-pin design --urdf X --controller nftsmc --mass-scale 0.8,1.2 --payload 0,2
--payload-frame tool0 --disturbance 5 --dt 1e-3 [--verify 200] [--json]`` prints the gains,
the bound Δ̄ on the lumped uncertainty, s*, the |e| bound, the reaching time, the peak
torque and (with ``--verify``) the Monte Carlo check, and writes the design as JSON
(``--out``), which ``simulate --gains-from`` and ``montecarlo --gains-from`` read.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from ..exceptions import InvalidInputError
from ..model.loader import load_model
from ..robust.budget import Uncertainty
from ..robust.designer import design
from ..robust.laws import LAWS
from ..study.samples import Study
from ..study.scenario import Scenario
from .options import key_values, urdf_path
from .output import output_file


def _pair(text: str) -> tuple[float, float]:
    """'0.8,1.2' -> (0.8, 1.2); '2' -> (2.0, 2.0)."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH numbers; got {text!r}") from None
    if len(values) == 1:
        values *= 2
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH (two numbers); got {text!r}")
    return values[0], values[1]


def _numbers(text: str):
    """'5' -> 5.0; '5,5,1' -> [5.0, 5.0, 1.0]."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or a comma list; got {text!r}"
                                         ) from None
    return values[0] if len(values) == 1 else values


def _order(text: str):
    return None if text.lower() in ("none", "exact") else int(text)


def add(commands) -> None:
    """Register ``design`` on the subcommands of ``nftsmc-pin``."""
    p = commands.add_parser(
        "design", help="robust gains from an uncertainty budget, with their guarantee",
        description="Bound the lumped uncertainty the budget can put on each joint, choose the "
                    "switching gain above it, and state what that guarantees (reaching, the "
                    "ultimate bounds on |s| and |e|, the sampled-data condition, the peak "
                    "torque against the URDF limits); --verify N checks it on N plants drawn "
                    "inside the budget. See docs/design.md.")
    p.add_argument("--urdf", required=True,
                   help="robot URDF (the nominal model), or an example-robot-data name (ur5, "
                        "panda, double_pendulum) (required)")
    p.add_argument("--lock", action="append", default=[], metavar="JOINT",
                   help="lock a joint at its neutral position (repeatable)")
    p.add_argument("--controller", choices=list(LAWS), default="nftsmc",
                   help="the sliding-mode law to design (default nftsmc)")
    _add_budget(p)
    _add_design_options(p)
    p.set_defaults(handler=run)


def _add_budget(p) -> None:
    """The options of the uncertainty budget: masses, payload, friction, torque, start."""
    p.add_argument("--mass-scale", type=_pair, default=(1.0, 1.0), metavar="LOW,HIGH",
                   help="factor on every link's mass and inertia (default 1,1)")
    p.add_argument("--payload", type=_pair, default=(0.0, 0.0), metavar="LOW,HIGH",
                   help="payload mass range [kg] (default 0,0)")
    p.add_argument("--payload-frame", help="frame carrying the payload (default: the last)")
    p.add_argument("--viscous", type=_pair, default=(0.0, 0.0), metavar="LOW,HIGH",
                   help="viscous friction [N m s/rad]")
    p.add_argument("--coulomb", type=_pair, default=(0.0, 0.0), metavar="LOW,HIGH",
                   help="Coulomb friction [N m]")
    p.add_argument("--disturbance", type=_numbers, default=0.0, metavar="D[,D...]",
                   help="bound on the external torque per joint [N m] (one or one per joint)")
    p.add_argument("--initial-error", type=_numbers, default=0.05, metavar="E[,E...]",
                   help="bound on |e(0)| per joint [rad] (default 0.05)")
    p.add_argument("--initial-rate", type=_numbers, default=0.0, metavar="R[,R...]",
                   help="bound on |ė(0)| per joint [rad/s] (default 0)")


def _add_design_options(p) -> None:
    """The options of the design itself, its verification and its outputs."""
    p.add_argument("--reference", action="append", default=[], metavar="KEY=VALUE",
                   help="as simulate's (kind=sinusoid|quintic, amplitude=, frequency=, offset=,"
                        " phase=, ...); default: 0.2 rad sinusoids at 0.25 Hz around the middle"
                        " of the joint limits")
    p.add_argument("--dt", type=float, default=1e-3, help="control period [s] (default 1e-3)")
    p.add_argument("--duration", type=float, default=4.0,
                   help="run length of the reference and of --verify [s] (default 4)")
    p.add_argument("--bandwidth", type=float, default=5.0, help="surface bandwidth [rad/s]")
    p.add_argument("--margin", type=float, default=0.2,
                   help="switching gain = (1 + margin) × the bound (default 0.2)")
    p.add_argument("--sampling-ratio", type=float, default=0.5,
                   help="dt K/φ of SMC and TSMC (default 0.5)")
    p.add_argument("--j", type=_order, default=None,
                   help="NFTSMC's sign order: none (exact, default) or an even integer")
    p.add_argument("--verify", type=int, default=0, metavar="N",
                   help="check the guarantee on N plants inside the budget (vertices first)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bound's samples and runs")
    p.add_argument("--workers", type=int, help="processes for --verify (default: the cores)")
    p.add_argument("--strict", action="store_true",
                   help="fail (exit 2) instead of returning a design whose guarantee is lost")
    p.add_argument("--out", default="results/design/design.json",
                   help="where to write the design as JSON (default results/design/design.json)")
    p.add_argument("--json", action="store_true", help="print only the JSON on stdout")


def run(args: argparse.Namespace) -> int:
    """Handler of ``nftsmc-pin design``; exit 1 when the verification fails."""
    out = output_file(args.out, "--out")  # checked before the work, as every command's
    args.urdf = urdf_path(args.urdf)
    model = load_model(args.urdf, lock_joints=tuple(args.lock))
    budget = Uncertainty(mass_scale=args.mass_scale, payload=args.payload,
                         payload_frame=args.payload_frame, viscous=args.viscous,
                         coulomb=args.coulomb, disturbance=args.disturbance,
                         initial_error=args.initial_error, initial_rate=args.initial_rate)
    reference = None
    if args.reference:
        spec = key_values(args.reference, "--reference")
        reference = Scenario(urdf=args.urdf, reference=spec).make_reference()
    result = design(model, args.controller, budget, dt=args.dt, reference=reference,
                    duration=args.duration, bandwidth=args.bandwidth, margin=args.margin,
                    sampling_ratio=args.sampling_ratio, j=args.j, seed=args.seed,
                    strict=args.strict)
    report = result.verify(args.verify, args.seed, workers=args.workers) if args.verify else None
    data = result.to_dict(report)
    data["urdf"], data["lock_joints"] = str(args.urdf), list(args.lock)
    out.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    if args.json:
        print(json.dumps(data, allow_nan=False))
    else:
        print(result.summary())
        if report is not None:
            print(report.summary())
        print(f"written to {out}")
    return 1 if report is not None and not report.passed else 0


def read_design(path) -> dict:
    """The ``controller`` and ``gains`` of a design JSON file (``design --out``).

    Raises:
        InvalidInputError: the file is missing, not JSON, or not a design.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InvalidInputError(f"--gains-from: no file {path}") from None
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"--gains-from: {path} is not a JSON file: {exc}") from None
    if (not isinstance(data, dict) or data.get("controller") not in LAWS
            or not isinstance(data.get("gains"), dict)):
        raise InvalidInputError(f"--gains-from: {path} is not a design (no 'controller' among "
                                f"{sorted(LAWS)} with 'gains'); write one with "
                                "nftsmc-pin design --out")
    return {"controller": data["controller"], "gains": data["gains"]}


def gains_from(path, values: dict, asked: str | None = None) -> dict:
    """Scenario ``values`` with the design's controller and gains (``simulate --gains-from``).

    Raises:
        InvalidInputError: the file is not a design, or ``asked`` (the --controller
            option) names another controller than the design's.
    """
    found = read_design(path)
    if asked is not None and asked != found["controller"]:
        raise InvalidInputError(f"--gains-from: {path} is a design for {found['controller']}; "
                                f"--controller asks {asked}")
    return {**values, "controller": found["controller"],
            "gains": {**values.get("gains", {}), **found["gains"]}}


def study_with_gains(study, path):
    """A study whose scenario runs the design's controller with its gains."""
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    found = read_design(path)
    scenario = dataclasses.replace(study.scenario, controller=found["controller"],
                                   gains=found["gains"])
    return Study(scenario, study.ranges)
