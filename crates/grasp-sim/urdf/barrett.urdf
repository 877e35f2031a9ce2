<?xml version="1.0"?>
<!-- Barrett-like hand (BH8-style) in primitives only (transsc-rs grasp-sim).
     Root link frame = GPG hand frame (x approach, y closing, z = x cross y; origin at the palm face).
     A box palm; finger_3 (the thumb, no spread) on the +y side; finger_1 (+z) and finger_2 (-z)
     on the -y side, each on a spread joint about the approach axis (0 = side by side, opposite the
     thumb; the simulator holds it at a set value). As in the BH8's kinematics, the spread axes are
     a_w = 0.025 m off the palm centre and the proximal (flexion) joints a further a_1 = 0.05 m out,
     at |y| = 0.075 (the link between them lies inside the palm, its knuckle sunk into the palm face), so
     the open hand takes objects up to about 0.13 m across. Two phalanges each (0.07, 0.056 m;
     the BH8's a_2 = 0.07, a_3 = 0.05 plus the tip); the proximal joint opens to 0 rad (the fingers
     straight along the approach, parallel, as a planner's box model of the hand assumes).
     Metres, kilograms, radians. -->
<robot name="transsc_barrett_like">
  <link name="palm">
    <inertial>
      <origin xyz="-0.035 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="3.7000e-03" ixy="0" ixz="0" iyy="1.3000e-03" iyz="0" izz="3.3800e-03"/>
    </inertial>
    <collision>
      <origin xyz="-0.035 0 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.17 0.09"/></geometry>
    </collision>
  </link>
  <link name="finger_3_link_1">
    <inertial>
      <origin xyz="0.035 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="6.8333e-06" ixy="0" ixz="0" iyy="3.6833e-05" iyz="0" izz="3.5333e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.035 0 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_3_joint_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_3_link_1"/>
    <origin xyz="0 0.075 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="1.6" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="finger_3_link_2">
    <inertial>
      <origin xyz="0.028 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="5.1250e-06" ixy="0" ixz="0" iyy="1.8805e-05" iyz="0" izz="1.7680e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.028 0 0" rpy="0 0 0"/>
      <geometry><box size="0.056 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_3_joint_2" type="revolute">
    <parent link="finger_3_link_1"/>
    <child link="finger_3_link_2"/>
    <origin xyz="0.07 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="0.8" effort="1.5" velocity="3.0"/>
  </joint>
  <link name="finger_1_link_0">
    <!-- The a_1 link: its mass along the link, inside the palm; its collider the knuckle at the
         flexion joint, sunk into the palm face. -->
    <inertial>
      <origin xyz="0 -0.025 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="7.2500e-06" ixy="0" ixz="0" iyy="1.2500e-06" iyz="0" izz="6.5000e-06"/>
    </inertial>
    <collision>
      <origin xyz="-0.005 -0.05 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.02"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_spread_joint" type="revolute">
    <parent link="palm"/>
    <child link="finger_1_link_0"/>
    <origin xyz="0 -0.025 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="3.1416" effort="2.0" velocity="2.0"/>
  </joint>
  <link name="finger_1_link_1">
    <inertial>
      <origin xyz="0.035 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="6.8333e-06" ixy="0" ixz="0" iyy="3.6833e-05" iyz="0" izz="3.5333e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.035 0 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint_1" type="revolute">
    <parent link="finger_1_link_0"/>
    <child link="finger_1_link_1"/>
    <origin xyz="0 -0.05 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.6" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="finger_1_link_2">
    <inertial>
      <origin xyz="0.028 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="5.1250e-06" ixy="0" ixz="0" iyy="1.8805e-05" iyz="0" izz="1.7680e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.028 0 0" rpy="0 0 0"/>
      <geometry><box size="0.056 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint_2" type="revolute">
    <parent link="finger_1_link_1"/>
    <child link="finger_1_link_2"/>
    <origin xyz="0.07 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.8" effort="1.5" velocity="3.0"/>
  </joint>
  <link name="finger_2_link_0">
    <!-- The a_1 link: its mass along the link, inside the palm; its collider the knuckle at the
         flexion joint, sunk into the palm face. -->
    <inertial>
      <origin xyz="0 -0.025 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="7.2500e-06" ixy="0" ixz="0" iyy="1.2500e-06" iyz="0" izz="6.5000e-06"/>
    </inertial>
    <collision>
      <origin xyz="-0.005 -0.05 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.02"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_spread_joint" type="revolute">
    <parent link="palm"/>
    <child link="finger_2_link_0"/>
    <origin xyz="0 -0.025 -0.025" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="3.1416" effort="2.0" velocity="2.0"/>
  </joint>
  <link name="finger_2_link_1">
    <inertial>
      <origin xyz="0.035 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="6.8333e-06" ixy="0" ixz="0" iyy="3.6833e-05" iyz="0" izz="3.5333e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.035 0 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint_1" type="revolute">
    <parent link="finger_2_link_0"/>
    <child link="finger_2_link_1"/>
    <origin xyz="0 -0.05 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.6" effort="2.0" velocity="3.0"/>
  </joint>
  <link name="finger_2_link_2">
    <inertial>
      <origin xyz="0.028 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="5.1250e-06" ixy="0" ixz="0" iyy="1.8805e-05" iyz="0" izz="1.7680e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.028 0 0" rpy="0 0 0"/>
      <geometry><box size="0.056 0.02 0.025"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint_2" type="revolute">
    <parent link="finger_2_link_1"/>
    <child link="finger_2_link_2"/>
    <origin xyz="0.07 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.8" effort="1.5" velocity="3.0"/>
  </joint>
</robot>
