"""The peak torque over the tube around the reference, against a pendulum's closed form."""

from __future__ import annotations

import numpy as np

import nftsmc_pin as nf
from nftsmc_pin.model.configuration import AngleChart
from nftsmc_pin.robust.bound import tube_torque

#: A pendulum about y, horizontal at q = 0: m = 1 kg, l = 0.5 m, I_yy = 0.01 kg m²; the
#: URDF's damping 0.1 N m s/rad and Coulomb friction 0.05 N m, which the laws feed forward.
PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="5"/>
    <dynamics damping="0.1" friction="0.05"/></joint>
</robot>"""
MGL, INERTIA = 9.81 * 0.5, 0.01 + 0.25  # [N m], [kg m²] about the axis


def test_the_tube_peak_is_the_pendulums_sup_over_its_tube(tmp_path):
    """|I a_ref(t) − m g l cos(q_ref(t) + e)| + I U + b |v_ref(t) + ė| + F_c, its sup on a
    dense grid of (t, e, ė): the sampled peak reaches it from below (within 1 %)."""
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM)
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
