"""A one-joint pendulum with URDF joint dynamics, whose torque is written out by hand."""

from __future__ import annotations

#: A pendulum about y, horizontal at q = 0: m = 1 kg, l = 0.5 m, I_yy = 0.01 kg m²; the
#: URDF's damping 0.1 N m s/rad and Coulomb friction 0.05 N m ({effort}: its limit [N m]).
PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="{effort}" velocity="5"/>
    <dynamics damping="0.1" friction="0.05"/></joint>
</robot>"""
#: m g l [N m] and the inertia about the axis, I_yy + m l² [kg m²]: τ = I q̈ − m g l cos q.
MGL, INERTIA = 9.81 * 0.5, 0.01 + 0.25
