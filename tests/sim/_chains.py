"""Planar chains of revolute joints as URDF text: the closed-form cases of the plant's tests.

Every axis is z, along gravity, so gravity exerts no torque; a link whose mass sits on its
joint's axis has M = I_zz exactly.
"""

from __future__ import annotations

LINK = """  <link name="{name}"><inertial><origin xyz="0 0 0"/><mass value="{mass}"/>
    <inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial></link>"""
JOINT = """  <joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-{limit}" upper="{limit}" effort="10" velocity="20"/>
    <dynamics damping="{b}" friction="{f}"/></joint>"""


def write_urdf(path, joints, limit: float = 3.0) -> str:
    """Write the chain to ``path``; joints = [(name, b, mass, I, x)] or (..., F_c) [SI].

    b is the joint's damping [N m s/rad], F_c its Coulomb friction [N m] (0 if not given),
    I the link's principal inertia [kg m²], x the joint's offset from its parent [m];
    ``limit`` the joints' position limits ±limit [rad].
    """
    parts = ['<robot name="chain">', '  <link name="base"/>']
    parent = "base"
    for name, b, mass, inertia, x, *friction in joints:
        child = f"{name}_link"
        parts += [LINK.format(name=child, mass=mass, i=inertia),
                  JOINT.format(name=name, parent=parent, child=child, x=x, b=b,
                               f=friction[0] if friction else 0, limit=limit)]
        parent = child
    path.write_text("\n".join([*parts, "</robot>"]))
    return str(path)
