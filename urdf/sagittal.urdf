<?xml version="1.0"?>
<!--
  Sagittal two-link model of Xing, Atkeson, Su and Stephens, "Gain Scheduled Control of
  Perturbed Standing Balance" (Table I lumped as in shared/models.md).

  Conventions: the robot faces +x; angles are positive counter-clockwise in the x-z plane
  (rotation about -y), so a positive ankle angle leans backward. Upright is q = 0.
  The foot is bolted to the ground at the ankle (sole at z = 0); it is massless.
  link "legs": both calves and both thighs; "trunk": pelvis and torso above the hip.
  The frame "head" marks the top of the torso (0.8308 m above the hip).
  Joint limits (position, effort) are the model's only copy: code reads them from here.
-->
<robot name="sagittal">
  <link name="foot"/>

  <joint name="ankle" type="revolute">
    <parent link="foot"/>
    <child link="legs"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.52" upper="0.79" effort="50" velocity="20"/>
  </joint>

  <link name="legs">
    <inertial>
      <origin xyz="0 0 0.4297" rpy="0 0 0"/>
      <mass value="19.474"/>
      <inertia ixx="1.2282" ixy="0" ixz="0" iyy="1.2282" iyz="0" izz="1.2282"/>
    </inertial>
  </link>

  <joint name="hip" type="revolute">
    <parent link="legs"/>
    <child link="trunk"/>
    <origin xyz="0 0 0.661" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.18" upper="0.52" effort="157" velocity="20"/>
  </joint>

  <link name="trunk">
    <inertial>
      <origin xyz="0 0 0.2611" rpy="0 0 0"/>
      <mass value="29.492"/>
      <inertia ixx="1.3251" ixy="0" ixz="0" iyy="1.3251" iyz="0" izz="1.3251"/>
    </inertial>
  </link>

  <joint name="head_joint" type="fixed">
    <parent link="trunk"/>
    <child link="head"/>
    <origin xyz="0 0 0.8308" rpy="0 0 0"/>
  </joint>

  <link name="head"/>
</robot>
