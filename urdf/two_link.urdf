<?xml version="1.0"?>
<!--
  The 2-link planar arm of Chaouech, Soltani, Telmoudi and Chaari, "Scalar Sign
  Function-Based NFTSMC for 2-DOF Robotic Arms" (Table I): m1 = 6 kg, m2 = 4 kg,
  l1 = 0.5 m, l2 = 0.4 m, g = 9.81 m/s^2.

  Modelled so that Pinocchio, with its default gravity (0, 0, -9.81), gives exactly the
  paper's eq. 3:
    * each link's mass is a point mass at the link's tip (zero rotational inertia);
    * the arm moves in the vertical x-z plane; both joints turn about -y, so that
      q1 is the angle of link 1 above the horizontal x axis, q2 the angle of link 2
      relative to link 1, and positive angles lift the arm (G uses cosines).
  Effort and velocity limits are not in the paper: they are generous values (about 3x
  the largest static gravity torque) for optional saturation studies.
  The visual geometry (thin cylinders, spheres at the masses) is for viewers only.
-->
<robot name="two_link">
  <material name="link_grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="mass_orange"><color rgba="0.95 0.5 0.1 1"/></material>

  <link name="base_link">
    <visual>
      <geometry><box size="0.08 0.08 0.08"/></geometry>
      <material name="link_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.5"/></geometry>
      <material name="link_grey"/>
    </visual>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="mass_orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="100" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.012" length="0.4"/></geometry>
      <material name="link_grey"/>
    </visual>
    <visual>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="mass_orange"/>
    </visual>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
  <link name="ee_link"/>
</robot>
