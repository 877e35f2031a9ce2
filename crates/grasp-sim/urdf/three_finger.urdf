<?xml version="1.0"?>
<!-- Underactuated 3-finger gripper, Robotiq 3F-like, in primitives only (transsc-rs grasp-sim).
     Root link frame = GPG hand frame (x approach, y closing, z = x cross y; origin at the palm face).
     One finger (finger_middle) on the +y side, two (finger_1 at +z, finger_2 at -z) on the -y side,
     each with three phalanges (0.05, 0.04, 0.03 m), their bases at |y| = 0.065 so the open hand
     takes objects up to 0.11 m across (the Robotiq 3F's encompassing grip reaches 0.155 m).
     Joint 1 opens to 0 rad (the fingers straight along the approach, parallel, as a planner's
     box model of the hand assumes); every joint closes towards its upper limit.
     Metres, kilograms, radians. -->
<robot name="transsc_three_finger">
  <link name="palm">
    <inertial>
      <origin xyz="-0.025 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="2.8083e-03" ixy="0" ixz="0" iyy="8.8333e-04" iyz="0" izz="2.3417e-03"/>
    </inertial>
    <collision>
      <origin xyz="-0.025 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.16 0.09"/></geometry>
    </collision>
  </link>
  <link name="finger_middle_link_1">
    <inertial>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="4.2708e-06" ixy="0" ixz="0" iyy="1.3021e-05" iyz="0" izz="1.2083e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_middle_joint_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_middle_link_1"/>
    <origin xyz="0 0.065 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="1.2" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="finger_middle_link_2">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="3.4167e-06" ixy="0" ixz="0" iyy="7.4167e-06" iyz="0" izz="6.6667e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_middle_joint_2" type="revolute">
    <parent link="finger_middle_link_1"/>
    <child link="finger_middle_link_2"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="1.2" effort="1.5" velocity="3.0"/>
  </joint>
  <link name="finger_middle_link_3">
    <inertial>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="2.5625e-06" ixy="0" ixz="0" iyy="3.8125e-06" iyz="0" izz="3.2500e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_middle_joint_3" type="revolute">
    <parent link="finger_middle_link_2"/>
    <child link="finger_middle_link_3"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="1.0" effort="1.0" velocity="3.0"/>
  </joint>
  <link name="finger_1_link_1">
    <inertial>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="4.2708e-06" ixy="0" ixz="0" iyy="1.3021e-05" iyz="0" izz="1.2083e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_1_link_1"/>
    <origin xyz="0 -0.065 0.03" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.2" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="finger_1_link_2">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="3.4167e-06" ixy="0" ixz="0" iyy="7.4167e-06" iyz="0" izz="6.6667e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint_2" type="revolute">
    <parent link="finger_1_link_1"/>
    <child link="finger_1_link_2"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.2" effort="1.5" velocity="3.0"/>
  </joint>
  <link name="finger_1_link_3">
    <inertial>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="2.5625e-06" ixy="0" ixz="0" iyy="3.8125e-06" iyz="0" izz="3.2500e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint_3" type="revolute">
    <parent link="finger_1_link_2"/>
    <child link="finger_1_link_3"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.0" effort="1.0" velocity="3.0"/>
  </joint>
  <link name="finger_2_link_1">
    <inertial>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="4.2708e-06" ixy="0" ixz="0" iyy="1.3021e-05" iyz="0" izz="1.2083e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_2_link_1"/>
    <origin xyz="0 -0.065 -0.03" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.2" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="finger_2_link_2">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="3.4167e-06" ixy="0" ixz="0" iyy="7.4167e-06" iyz="0" izz="6.6667e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint_2" type="revolute">
    <parent link="finger_2_link_1"/>
    <child link="finger_2_link_2"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.2" effort="1.5" velocity="3.0"/>
  </joint>
  <link name="finger_2_link_3">
    <inertial>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="2.5625e-06" ixy="0" ixz="0" iyy="3.8125e-06" iyz="0" izz="3.2500e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint_3" type="revolute">
    <parent link="finger_2_link_2"/>
    <child link="finger_2_link_3"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.0" effort="1.0" velocity="3.0"/>
  </joint>
</robot>
