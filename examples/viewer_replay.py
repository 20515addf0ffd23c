"""Replay a paper run in 3-D: a self-contained HTML animation, or live in meshcat (extra viz)."""

import argparse

from nftsmc_pin.paper import paper_urdf
from nftsmc_pin.reproduction import run_paper

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--duration", type=float, default=20.0, help="simulated time [s]")
parser.add_argument("--html", default="results/paper_nftsmc.html", help="the HTML file")
parser.add_argument("--live", action="store_true",
                    help="also replay live in a meshcat viewer on 127.0.0.1 (Ctrl-C to stop)")
args = parser.parse_args()

from nftsmc_pin.viz.viewer import export_html, replay, show  # noqa: E402 (needs the viz extra)

result = run_paper(dt=1e-3, duration=args.duration, controllers=("NFTSMC",))["NFTSMC"]
# The reference is the translucent ghost; the orange line is the end-effector's path.
print("wrote", export_html(result, args.html, paper_urdf()))
if args.live:
    with show(paper_urdf()) as view:
        print("open", view.url)
        view.wait_for_browser()
        replay(result, None, viewer=view, speed=1.0)
