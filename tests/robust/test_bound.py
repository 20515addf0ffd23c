"""The peak torque over the tube around the reference, against a pendulum's closed form."""

from __future__ import annotations

import numpy as np

import nftsmc_pin as nf
from nftsmc_pin.model.configuration import AngleChart
from nftsmc_pin.robust.bound import tube_torque
from tests._pendulum import INERTIA, MGL, PENDULUM


def test_the_tube_peak_is_the_pendulums_sup_over_its_tube(tmp_path):
    """|I a_ref(t) − m g l cos(q_ref(t) + e)| + I U + b |v_ref(t) + ė| + F_c, its sup on a
    dense grid of (t, e, ė): the sampled peak reaches it from below (within 1 %)."""
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM.format(effort=10))
    model = nf.load_model(path)
    t = np.linspace(0.0, 5.0, 501)
    reference = nf.SinusoidReference(offset=0.4, amplitude=0.3, frequency=0.2)
    q_ref, v_ref, a_ref = reference.sample(model, t)
    e_region, ed_region, a_law = np.array([0.1]), np.array([0.5]), np.array([2.0])
    found = tube_torque(model, AngleChart(model), (q_ref, v_ref, a_ref), e_region, ed_region,
                        a_law, n_states=4000, seed=3)
    e = np.linspace(-0.1, 0.1, 201)[:, None]
    own = np.abs(INERTIA * a_ref[:, 0][None, :] - MGL * np.cos(q_ref[:, 0][None, :] + e))
    speed = np.abs(v_ref[:, 0]) + 0.5  # |v_ref + ė| at its largest, ė at a corner
    sup = float((own + INERTIA * 2.0 + 0.1 * speed[None, :] + 0.05).max())
    assert sup * 0.99 <= found[0] <= sup * (1 + 1e-12)
