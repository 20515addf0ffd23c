"""Computed torque's error on the SO-100 is the zero-order hold's: held torque, exact model.

Runs the command line's default run (``nftsmc-pin simulate --urdf so100 --controller
computed_torque --duration 5``), then replays it outside the library with the same
reference, gains (kp = 100, kd = 20), period (1 ms) and initial state on the exact model,
integrated by RK4 with the torque held over each period, three ways:

* plain: τ_k = RNEA(q_k, v_k, a_ref − kp e − kd ė), the torque of the period's start
  (``ComputedTorque(model, hold_period=None)``);
* mid-period, Taylor: the same law evaluated at the state predicted half a period ahead,
  q + v dt/2 + a dt²/8, v + a dt/2 (a the plain law's acceleration), against the
  reference predicted the same way from (q_ref, v_ref, a_ref), a_ref held: what the
  library's computed torque does by default (``hold_period="dt"``);
* mid-period, exact reference: the same, against the reference's mid-period values
  (the means of instants k and k + 1): the held torque is then the period's average to
  second order in dt.

Prints max |e| per joint over the last second for the library's run and the replays; the
library's run and the Taylor replay agree to about 1e-9 rad. a_ref is the central
difference of the run's v_ref (the replay's, not the library's).

Usage::

    python benchmarks/zero_order_hold.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

import nftsmc_pin as nf

KP, KD, DT = 100.0, 20.0, 1e-3


def _rk4(model, data, q, v, tau, h):
    """One RK4 step of q̈ = ABA(q, v, τ) with τ held."""
    def f(q, v):
        return v, pin.aba(model, data, q, v, tau)

    k1 = f(q, v)
    k2 = f(q + h / 2 * k1[0], v + h / 2 * k1[1])
    k3 = f(q + h / 2 * k2[0], v + h / 2 * k2[1])
    k4 = f(q + h * k3[0], v + h * k3[1])
    return (q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def replay(model, result, mode: str) -> np.ndarray:
    """The max |e| per joint over the last second of the replay [rad].

    ``mode``: ``"plain"``, ``"taylor"`` or ``"exact"`` (see the module docstring).
    """
    data, plant = model.createData(), model.createData()
    t, q_ref, v_ref = result.t, result.q_ref, result.v_ref
    a_ref = np.gradient(v_ref, DT, axis=0)
    q, v = result.q[0].copy(), result.v[0].copy()
    errors = []
    for k in range(len(t) - 1):
        a = a_ref[k] - KP * (q - q_ref[k]) - KD * (v - v_ref[k])
        if mode == "plain":
            tau = pin.rnea(model, data, q, v, a)
        else:
            q_mid, v_mid = q + 0.5 * DT * v + 0.125 * DT * DT * a, v + 0.5 * DT * a
            if mode == "exact":
                half = [0.5 * (x[k] + x[k + 1]) for x in (q_ref, v_ref, a_ref)]
            else:
                half = [q_ref[k] + 0.5 * DT * v_ref[k] + 0.125 * DT * DT * a_ref[k],
                        v_ref[k] + 0.5 * DT * a_ref[k], a_ref[k]]
            a_mid = half[2] - KP * (q_mid - half[0]) - KD * (v_mid - half[1])
            tau = pin.rnea(model, data, q_mid, v_mid, a_mid)
        q, v = _rk4(model, plant, q, v, tau, DT)
        errors.append(q - q_ref[k + 1])
    last = t[1:] >= t[-1] - 1.0
    return np.abs(np.array(errors)[last]).max(axis=0)


def main() -> int:
    with tempfile.TemporaryDirectory() as folder:
        subprocess.run([sys.executable, "-m", "nftsmc_pin.cli", "simulate", "--urdf", "so100",
                        "--controller", "computed_torque", "--duration", "5", "--no-figures",
                        "--quiet", "--out", folder], check=True, capture_output=True)
        result = nf.Result.load(Path(folder) / "result.npz")
    model = nf.load_model(nf.example_robot_urdf("so100"))
    last = result.t >= result.t[-1] - 1.0
    np.set_printoptions(precision=2)
    print("joints               ", [model.names[i] for i in range(1, model.njoints)])
    print("library run          ", np.abs(result.e[last]).max(axis=0))
    print("replay, plain        ", replay(model, result, "plain"))
    print("replay, mid, Taylor  ", replay(model, result, "taylor"))
    print("replay, mid, exact   ", replay(model, result, "exact"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
