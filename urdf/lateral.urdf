<?xml version="1.0"?>
<!--
  Lateral (frontal-plane) six-link model of Xing, Atkeson, Su and Stephens, "Gain Scheduled
  Control of Perturbed Standing Balance", section III, with the link data of Table I
  (shared/models.md). The paper's six links are both calves, both thighs, the pelvis and the
  torso; the feet are 0.5 kg sole bodies (models.md: a swing foot needs a body).

  Conventions: the robot faces +x, left is +y, the motion is in the y-z plane. Upright is q = 0.
  The tree is rooted at the pelvis (the middle of the hip-to-hip bar, 0.661 m up); the model file
  config/models/lateral.yaml adds the planar floating base (y, z, roll) that carries it, and the
  feet are contacts, not joints to the world.
  Revolute joints measure the upper link's roll relative to the lower one, about +x on the left
  leg and the waist and about -x on the right leg (the legs are mirror images): a positive left
  ankle angle tilts the left calf towards -y (the right), a positive right ankle angle tilts the
  right calf towards +y. The knees are prismatic, positive when the leg lengthens.
  The knee's spring (1e4 N/m) and damper (5e3 N s/m) are passive elements listed in the model file.
  Knee travel (+-0.1 m) and knee force (1000 N) are our choice: the paper gives none.
  The ankle sits at sole level (z = 0); each sole is 0.20 m x 0.10 m, centred under its ankle.
  The frame "head" marks the top of the torso (1.314 m up).
  Joint limits (position, effort) are the model's only copy: code reads them from here.
-->
<robot name="lateral">
  <link name="pelvis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="7.373"/>
      <inertia ixx="0.2584" ixy="0" ixz="0" iyy="0.2584" iyz="0" izz="0.2584"/>
    </inertial>
  </link>

  <!-- left leg, from the hip down -->
  <joint name="left_hip" type="revolute">
    <parent link="pelvis"/>
    <child link="left_thigh"/>
    <origin xyz="0 0.0889 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.95" upper="0.95" effort="107" velocity="20"/>
  </joint>
  <link name="left_thigh">
    <inertial>
      <origin xyz="0 0 -0.066" rpy="0 0 0"/>
      <mass value="4.8685"/>
      <inertia ixx="0.1741" ixy="0" ixz="0" iyy="0.1741" iyz="0" izz="0.1741"/>
    </inertial>
  </link>
  <joint name="left_knee" type="prismatic">
    <parent link="left_thigh"/>
    <child link="left_calf"/>
    <origin xyz="0 0 -0.3305" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.1" upper="0.1" effort="1000" velocity="2"/>
  </joint>
  <link name="left_calf">
    <inertial>
      <origin xyz="0 0 -0.066" rpy="0 0 0"/>
      <mass value="4.8685"/>
      <inertia ixx="0.1741" ixy="0" ixz="0" iyy="0.1741" iyz="0" izz="0.1741"/>
    </inertial>
  </link>
  <joint name="left_ankle" type="revolute">
    <parent link="left_calf"/>
    <child link="left_foot"/>
    <origin xyz="0 0 -0.3305" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.45" upper="0.45" effort="167" velocity="20"/>
  </joint>
  <link name="left_foot">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00043" ixy="0" ixz="0" iyy="0.00168" iyz="0" izz="0.00208"/>
    </inertial>
  </link>

  <!-- waist and torso -->
  <joint name="waist" type="revolute">
    <parent link="pelvis"/>
    <child link="torso"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.95" upper="0.95" effort="245" velocity="20"/>
  </joint>
  <link name="torso">
    <inertial>
      <origin xyz="0 0 0.1407" rpy="0 0 0"/>
      <mass value="22.119"/>
      <inertia ixx="0.7752" ixy="0" ixz="0" iyy="0.7752" iyz="0" izz="0.7752"/>
    </inertial>
  </link>
  <joint name="head_joint" type="fixed">
    <parent link="torso"/>
    <child link="head"/>
    <origin xyz="0 0 0.653" rpy="0 0 0"/>
  </joint>
  <link name="head"/>

  <!-- right leg, the mirror image of the left -->
  <joint name="right_hip" type="revolute">
    <parent link="pelvis"/>
    <child link="right_thigh"/>
    <origin xyz="0 -0.0889 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.95" upper="0.95" effort="107" velocity="20"/>
  </joint>
  <link name="right_thigh">
    <inertial>
      <origin xyz="0 0 -0.066" rpy="0 0 0"/>
      <mass value="4.8685"/>
      <inertia ixx="0.1741" ixy="0" ixz="0" iyy="0.1741" iyz="0" izz="0.1741"/>
    </inertial>
  </link>
  <joint name="right_knee" type="prismatic">
    <parent link="right_thigh"/>
    <child link="right_calf"/>
    <origin xyz="0 0 -0.3305" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.1" upper="0.1" effort="1000" velocity="2"/>
  </joint>
  <link name="right_calf">
    <inertial>
      <origin xyz="0 0 -0.066" rpy="0 0 0"/>
      <mass value="4.8685"/>
      <inertia ixx="0.1741" ixy="0" ixz="0" iyy="0.1741" iyz="0" izz="0.1741"/>
    </inertial>
  </link>
  <joint name="right_ankle" type="revolute">
    <parent link="right_calf"/>
    <child link="right_foot"/>
    <origin xyz="0 0 -0.3305" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.45" upper="0.45" effort="167" velocity="20"/>
  </joint>
  <link name="right_foot">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00043" ixy="0" ixz="0" iyy="0.00168" iyz="0" izz="0.00208"/>
    </inertial>
  </link>
</robot>
