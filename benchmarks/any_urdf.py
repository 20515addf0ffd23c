"""Every law with its default gains on real arms, each run as a new user would start it.

For each robot and law, ``nftsmc-pin simulate --urdf ROBOT --controller LAW --duration 5``
(the command line's default run, nothing else given) and four checks on its result:

* converged: every joint within 1e-3 rad of the reference over the last second;
* torque: the commanded torque within the URDF's effort limits on every joint;
* limits: the reference inside the URDF's position limits on every joint;
* no divergence (the run ends).

Usage::

    python benchmarks/any_urdf.py                    # the seven arms, four laws
    python benchmarks/any_urdf.py --all              # every fixed-base arm with a name
    python benchmarks/any_urdf.py --robots ur5 z1 --laws nftsmc
    python benchmarks/any_urdf.py --markdown         # the table of docs/any_urdf.md
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import nftsmc_pin as nf

ROOT = Path(__file__).resolve().parents[1]
#: The seven arms the checks were first made on; Panda's fingers locked.
ARMS = {
    "paper": [str(ROOT / "urdf" / "two_link.urdf")],
    "ur3": ["ur3"],
    "ur10": ["ur10"],
    "panda": ["panda", "--lock", "panda_finger_joint1", "--lock", "panda_finger_joint2"],
    "xarm7": ["xarm7"],
    "z1": ["z1"],
    "so100": ["so100"],
}
#: Joints the other arms lock, as the Panda's fingers: talos_left_arm's gripper has 1 N m of
#: Coulomb friction against a 1 N m effort limit, so no torque within it moves the joint
#: (load_model warns of it with a ModelWarning).
LOCKED = {"talos_left_arm": ["--lock", "gripper_left_joint"]}
LAWS = ("nftsmc", "smc", "tsmc", "computed_torque")
TOLERANCE = 1e-3  # [rad]


def run_one(arguments: list[str], law: str, folder: Path) -> dict:
    """One default run from the command line, and its four checks."""
    command = [sys.executable, "-m", "nftsmc_pin.cli", "simulate", "--urdf", *arguments,
               "--controller", law, "--duration", "5", "--no-figures", "--quiet", "--json",
               "--out", str(folder)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        lines = (done.stderr.strip() or done.stdout.strip()).splitlines()
        return {"ok": False, "error": lines[-1] if lines else f"exit {done.returncode}",
                "seconds": seconds}
    result = nf.Result.load(folder / "result.npz")
    scenario = json.loads(done.stdout)["settings"]["scenario"]
    model = nf.load_model(scenario["urdf"], lock_joints=scenario.get("lock_joints") or None)
    last = result.t >= result.t[-1] - 1.0
    error = float(np.abs(result.e[last]).max())
    effort = np.where(model.effortLimit > 0, model.effortLimit, np.inf)
    torque = float((np.abs(result.tau) / effort).max())
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    limited = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
    outside = ((result.q_ref < lower - 1e-9) | (result.q_ref > upper + 1e-9))[:, limited]
    checks = {"converged": error <= TOLERANCE, "torque": torque <= 1.0 + 1e-9,
              "limits": not outside.any()}
    return {"ok": all(checks.values()), **checks, "error_last_second": error,
            "torque_over_limit": torque, "seconds": seconds,
            "substeps": result.settings.get("substeps"),
            "gains_source": result.settings.get("gains_source")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=None)
    parser.add_argument("--all", action="store_true", help="every fixed-base arm with a name")
    parser.add_argument("--laws", nargs="+", default=list(LAWS))
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    robots = dict(ARMS)
    if args.all:
        from nftsmc_pin.model.robots import robot_names
        robots.update({name: [name, *LOCKED.get(name, [])] for name in robot_names(kind="arm")
                       if name not in robots})
    if args.robots:
        robots = {name: robots.get(name, [name, *LOCKED.get(name, [])]) for name in args.robots}
    rows, passed = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for robot, arguments in robots.items():
            for law in args.laws:
                row = run_one(arguments, law, Path(tmp) / f"{robot}-{law}")
                rows.append((robot, law, row))
                passed += row["ok"]
                print(_line(robot, law, row, args.markdown), flush=True)
    print(f"\n{passed} of {len(rows)} runs pass every check")
    return 0 if passed == len(rows) else 1


def _line(robot: str, law: str, row: dict, markdown: bool) -> str:
    if "error" in row:
        text = f"FAILED: {row['error']}"
        return f"| {robot} | {law} | {text} |" if markdown else f"{robot:8s} {law:16s} {text}"
    verdict = "pass" if row["ok"] else "FAIL " + ",".join(
        k for k in ("converged", "torque", "limits") if not row[k])
    cells = (f"{row['error_last_second']:.1e}", f"{row['torque_over_limit']:.2f}",
             "inside" if row["limits"] else "outside", str(row["substeps"]),
             str(row["gains_source"]), f"{row['seconds']:.1f}", verdict)
    if markdown:
        return f"| {robot} | {law} | " + " | ".join(cells) + " |"
    return f"{robot:8s} {law:16s} " + "  ".join(f"{c:>9s}" for c in cells)


if __name__ == "__main__":
    raise SystemExit(main())
