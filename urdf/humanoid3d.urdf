<?xml version="1.0"?>
<!--
  3-D humanoid model of Xing, Atkeson, Su and Stephens, "Gain Scheduled Control of Perturbed
  Standing Balance", section IV, with the link data of Table I (shared/models.md): per leg a calf,
  a thigh and a 0.5 kg sole body, the pelvis (its width the hip-to-hip distance, 0.1778 m) and the
  torso. 13 revolute joints: per leg ankle roll, ankle pitch, ankle yaw, knee, hip roll and hip
  pitch, and the waist (roll, as in the lateral model). The links between the joints of one ankle
  or hip are massless.

  Conventions: the robot faces +x, left is +y. The tree is rooted at the pelvis (the middle of the
  hip-to-hip bar); the model file config/models/3d.yaml adds the floating base (x, y, z, yaw,
  pitch, roll) that carries it, and the feet are contacts, not joints to the world.
  q = 0 is the standing posture, not straight legs: the knees cannot bend forward (0 < knee <
  2 rad, models.md), so the robot stands with them bent by 0.2 rad, the calves leaning 0.1 rad
  forward, the thighs 0.1 rad back and the torso upright (pelvis 0.6577 m up, head 1.3107 m).
  This stance is built into the joint origins, and the limits below are the models.md limits
  shifted by it: a physical knee angle is the joint angle + 0.2, a physical hip or ankle pitch
  angle the joint angle - 0.1.
  Pitch joints turn about +y: a positive angle leans the upper body back relative to the lower
  (the sagittal model's sign; a positive knee angle bends the knee). Roll joints turn about -x on
  the left leg and +x on the right (the lateral model's sign: the legs are mirror images), the
  waist about +x; ankle yaw about +z on the left, -z on the right.
  The ankle sits at sole level; each sole is 0.20 m x 0.10 m, centred under its ankle.
  The frame "head" marks the top of the torso.
  Joint limits (position, effort) are the model's only copy: code reads them from here.
  Limits: planar models' where they exist (ankle pitch 50 Nm and hip pitch 157 Nm from the
  sagittal model, per joint; ankle roll 167 Nm, hip roll 107 Nm, waist 245 Nm from the lateral
  model), ankle yaw |q| < 0.7 rad at 74 Nm, knee 293 Nm.
-->
<robot name="humanoid3d">
  <link name="pelvis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="7.373"/>
      <inertia ixx="0.2584" ixy="0" ixz="0" iyy="0.2584" iyz="0" izz="0.2584"/>
    </inertial>
  </link>

  <!-- left leg, from the hip down -->
  <joint name="left_hip_pitch" type="revolute">
    <!-- stance: the thigh leans back 0.1 rad (hip pitch -0.1 built in) -->
    <parent link="pelvis"/>
    <child link="left_hip"/>
    <origin xyz="0 0.0889 0" rpy="0 -0.1 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.08" upper="0.62" effort="157" velocity="20"/>
  </joint>
  <link name="left_hip"/>
  <joint name="left_hip_roll" type="revolute">
    <parent link="left_hip"/>
    <child link="left_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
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
  <joint name="left_knee" type="revolute">
    <!-- stance: the knee bent 0.2 rad (built in); it cannot bend forward -->
    <parent link="left_thigh"/>
    <child link="left_calf"/>
    <origin xyz="0 0 -0.3305" rpy="0 0.2 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.8" effort="293" velocity="20"/>
  </joint>
  <link name="left_calf">
    <inertial>
      <origin xyz="0 0 -0.066" rpy="0 0 0"/>
      <mass value="4.8685"/>
      <inertia ixx="0.1741" ixy="0" ixz="0" iyy="0.1741" iyz="0" izz="0.1741"/>
    </inertial>
  </link>
  <joint name="left_ankle_yaw" type="revolute">
    <!-- stance: the calf leans forward 0.1 rad (ankle pitch -0.1 built in): the foot is level -->
    <parent link="left_calf"/>
    <child link="left_ankle"/>
    <origin xyz="0 0 -0.3305" rpy="0 -0.1 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7" upper="0.7" effort="74" velocity="20"/>
  </joint>
  <link name="left_ankle"/>
  <joint name="left_ankle_pitch" type="revolute">
    <parent link="left_ankle"/>
    <child link="left_ankle_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.42" upper="0.89" effort="50" velocity="20"/>
  </joint>
  <link name="left_ankle_pitch_link"/>
  <joint name="left_ankle_roll" type="revolute">
    <parent link="left_ankle_pitch_link"/>
    <child link="left_foot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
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
  <joint name="right_hip_pitch" type="revolute">
    <!-- stance: the thigh leans back 0.1 rad (hip pitch -0.1 built in) -->
    <parent link="pelvis"/>
    <child link="right_hip"/>
    <origin xyz="0 -0.0889 0" rpy="0 -0.1 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.08" upper="0.62" effort="157" velocity="20"/>
  </joint>
  <link name="right_hip"/>
  <joint name="right_hip_roll" type="revolute">
    <parent link="right_hip"/>
    <child link="right_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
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
  <joint name="right_knee" type="revolute">
    <!-- stance: the knee bent 0.2 rad (built in); it cannot bend forward -->
    <parent link="right_thigh"/>
    <child link="right_calf"/>
    <origin xyz="0 0 -0.3305" rpy="0 0.2 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="1.8" effort="293" velocity="20"/>
  </joint>
  <link name="right_calf">
    <inertial>
      <origin xyz="0 0 -0.066" rpy="0 0 0"/>
      <mass value="4.8685"/>
      <inertia ixx="0.1741" ixy="0" ixz="0" iyy="0.1741" iyz="0" izz="0.1741"/>
    </inertial>
  </link>
  <joint name="right_ankle_yaw" type="revolute">
    <!-- stance: the calf leans forward 0.1 rad (ankle pitch -0.1 built in): the foot is level -->
    <parent link="right_calf"/>
    <child link="right_ankle"/>
    <origin xyz="0 0 -0.3305" rpy="0 -0.1 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.7" upper="0.7" effort="74" velocity="20"/>
  </joint>
  <link name="right_ankle"/>
  <joint name="right_ankle_pitch" type="revolute">
    <parent link="right_ankle"/>
    <child link="right_ankle_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.42" upper="0.89" effort="50" velocity="20"/>
  </joint>
  <link name="right_ankle_pitch_link"/>
  <joint name="right_ankle_roll" type="revolute">
    <parent link="right_ankle_pitch_link"/>
    <child link="right_foot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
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
