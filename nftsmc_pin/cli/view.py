"""``nftsmc-pin view URDF``: a robot in a live 3-D viewer; and the live replays of runs."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .options import URDF_HELP, parse_values, urdf_path


def add(commands) -> None:
    """Register ``view`` on the subcommands of ``nftsmc-pin``."""
    view = commands.add_parser(
        "view", help="show a URDF's robot in a live 3-D viewer (meshcat)",
        description="Serve a meshcat scene of the robot at a configuration (neutral by "
                    "default) until Ctrl-C. Needs the extra nftsmc-pin[viz].")
    view.add_argument("urdf", help=f"the robot: {URDF_HELP}")
    view.add_argument("--q", type=parse_values, metavar="Q1,Q2,...",
                      help="the configuration, one value per nq [rad or m] (default: neutral)")
    view.add_argument("--lock", action="append", default=[], metavar="JOINT",
                      help="lock this joint at its neutral position (repeatable)")
    view.add_argument("--host", default="127.0.0.1",
                      help="address the viewer listens on (default 127.0.0.1: this machine "
                           "only; 0.0.0.0: every interface)")
    view.add_argument("--open", action="store_true",
                      help="open it in the default browser (default: only print its address)")
    view.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Serve the robot's scene until Ctrl-C (then :func:`nftsmc_pin.cli.main` exits 130)."""
    from ..viz.viewer import show

    q = None if args.q is None else np.atleast_1d(args.q)  # show() checks size and type
    with show(urdf_path(args.urdf), q, lock_joints=args.lock, host=args.host,
              open_browser=args.open) as view:
        print(f"meshcat viewer at {view.url} (Ctrl-C to stop)", flush=True)
        serve_until_interrupted()
    return 0


def serve_until_interrupted() -> None:
    """Sleep until Ctrl-C (the viewer's server runs in its own process).

    The KeyboardInterrupt goes on, so that the viewer is closed and the command exits 130
    (interrupted), as every command stopped by Ctrl-C does.
    """
    while True:
        time.sleep(3600)


def replay_live(results: dict, urdf, lock_joints=()) -> None:
    """``--meshcat``: replay the runs in a live viewer once a browser connects; serve to Ctrl-C.

    Ctrl-C, while waiting for the browser, replaying or serving, closes the viewer and goes
    on as a KeyboardInterrupt (the command exits 130; its results are already written).
    """
    from ..viz.viewer import replay, show

    with show(urdf, lock_joints=lock_joints) as view:
        print(f"meshcat viewer at {view.url} : the replay starts when a browser opens it "
              "(Ctrl-C to stop)", file=sys.stderr, flush=True)
        view.wait_for_browser()
        for name, result in results.items():
            print(f"  replaying {name}", file=sys.stderr, flush=True)
            replay(result, None, viewer=view)
        print("replay done; Ctrl-C to stop the viewer", file=sys.stderr, flush=True)
        serve_until_interrupted()
