"""Time ``load_model`` (with its physical checks) against Pinocchio's bare parse.

Run: ``python benchmarks/load_model.py`` (needs the test extra for the UR5 and Panda).
Prints, per robot, the median time of ``nftsmc_pin.load_model`` and of
``pinocchio.buildModelFromXML`` on the same text, and the checks' share: reading the
description (``urdf_checks.read_description``), checking it, and the mass matrix at the
neutral configuration.
"""

from __future__ import annotations

import argparse

import pinocchio as pin
from _timing import median_time  # benchmarks/_timing.py, beside this script

import nftsmc_pin as nf
from nftsmc_pin.model import urdf_checks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--number", type=int, default=20)
    args = parser.parse_args()
    robots = {"two_link": (nf.paper_urdf(), ()),
              "ur5": (nf.example_robot_urdf("ur5"), ()),
              "panda": (nf.example_robot_urdf("panda"),
                        ("panda_finger_joint1", "panda_finger_joint2"))}
    print(f"{'robot':10} {'load_model':>12} {'pin parse':>12} {'description':>12} "
          f"{'mass matrix':>12}   [ms, median of {args.repeats} x {args.number}]")
    for name, (path, lock) in robots.items():
        text = path.read_text()
        model = nf.load_model(path, lock_joints=lock)
        description = urdf_checks.read_description(text)
        load = median_time(lambda p=path, k=lock: nf.load_model(p, lock_joints=k),
                           args.repeats, args.number)
        parse = median_time(lambda t=text: pin.buildModelFromXML(t), args.repeats, args.number)
        read = median_time(lambda t=text, n=name: urdf_checks.check_description(
            urdf_checks.read_description(t), n), args.repeats, args.number)
        mass = median_time(lambda m=model, n=name: urdf_checks.check_mass_matrix(m, n),
                           args.repeats, args.number)
        assert description.joints  # the description was read
        print(f"{name:10} {load * 1e3:12.3f} {parse * 1e3:12.3f} {read * 1e3:12.3f} "
              f"{mass * 1e3:12.3f}")


if __name__ == "__main__":
    main()
