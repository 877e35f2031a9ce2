<?xml version="1.0"?>
<!-- Parallel-jaw gripper, Robotiq 2F-85-like, in primitives only (transsc-rs grasp-sim).
     The root link frame is the GPG hand frame: origin at the centre of the palm face between
     the finger bases, x the approach (palm -> fingertips), y the closing direction, z = x cross y.
     Metres, kilograms. Dimensions follow HandGeometry::ROBOTIQ_2F85 (PointNetGPD params.json):
     max opening 0.085, finger width 0.0255, finger depth 0.125, finger height 0.030.
     Each finger slides 0 (open) .. 0.0425 (closed, at the centre); the right one mimics the left. -->
<robot name="transsc_parallel_jaw">
  <link name="palm">
    <inertial>
      <origin xyz="-0.01275 0 0" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="9.6980e-04" ixy="0" ixz="0" iyy="7.7512e-05" iyz="0" izz="9.5731e-04"/>
    </inertial>
    <collision>
      <origin xyz="-0.01275 0 0" rpy="0 0 0"/>
      <geometry><box size="0.0255 0.136 0.03"/></geometry>
    </collision>
  </link>
  <link name="left_finger">
    <inertial>
      <origin xyz="0.0625 0.05525 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="7.7512e-06" ixy="0" ixz="0" iyy="8.2625e-05" iyz="0" izz="8.1376e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.0625 0.05525 0" rpy="0 0 0"/>
      <geometry><box size="0.125 0.0255 0.03"/></geometry>
    </collision>
  </link>
  <link name="right_finger">
    <inertial>
      <origin xyz="0.0625 -0.05525 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="7.7512e-06" ixy="0" ixz="0" iyy="8.2625e-05" iyz="0" izz="8.1376e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.0625 -0.05525 0" rpy="0 0 0"/>
      <geometry><box size="0.125 0.0255 0.03"/></geometry>
    </collision>
  </link>
  <joint name="left_finger_joint" type="prismatic">
    <parent link="palm"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.0425" effort="60" velocity="0.2"/>
  </joint>
  <joint name="right_finger_joint" type="prismatic">
    <parent link="palm"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.0425" effort="60" velocity="0.2"/>
    <mimic joint="left_finger_joint" multiplier="1" offset="0"/>
  </joint>
</robot>
