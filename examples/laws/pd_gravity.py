"""PD control with gravity compensation: a law of one's own, as nftsmc-pin runs it.

tau = G(q) - kp e - kd ė, with e = q ⊖ q_ref and ė = v - v_ref: the law many arms run in
their joints, which knows the robot's gravity but not its inertia. It is a plain class:
``PDGravity(model, **gains)`` with ``compute(q, v, q_ref, v_ref, a_ref)``; nftsmc-pin runs it
in simulations, studies (on every engine: workers import this module) and tuning.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class PDGravity:
    """PD with gravity compensation; gains kp [N m/rad] and kd [N m s/rad], >= 0."""

    name = "PD+G"  # the name of its rows in a study's table (default: the class name)
    sliding_unit = "rad/s"  # what its s, reported as ė, is measured in (for figures)

    def __init__(self, model: pin.Model, kp=200.0, kd=30.0):
        self.gains = {name: np.broadcast_to(np.asarray(value, dtype=float), model.nv).copy()
                      for name, value in (("kp", kp), ("kd", kd))}
        if any((gain < 0).any() for gain in self.gains.values()):
            raise ValueError(f"PDGravity: kp and kd must be >= 0; got {kp!r}, {kd!r}")
        self.model, self.data = model, model.createData()

    def compute(self, q, v, q_ref, v_ref, a_ref):
        """The torque [N m] for the measured state and the reference."""
        e = pin.difference(self.model, q_ref, q)
        gravity = pin.computeGeneralizedGravity(self.model, self.data, q)
        return gravity - self.gains["kp"] * e - self.gains["kd"] * (v - v_ref)
