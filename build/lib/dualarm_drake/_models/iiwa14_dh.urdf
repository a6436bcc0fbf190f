<?xml version="1.0"?>
<!-- GENERATED FILE, do not edit: regenerate with `python scripts/generate_iiwa14_model.py`.
     KUKA LBR iiwa14 from Liu et al. 2021 (Sensors 21, 4653): kinematics from the standard
     D-H Table 2 (link i frame = D-H frame i-1 turned by q_i), masses from Table 1.
     COMs and inertias are not in the paper: they are the IFL-CAMP iiwa_stack iiwa14.xacro
     values (whose masses equal Table 1), mapped into these link frames at q = 0.
     Joint limits: +-170/120/170/120/170/120/175 deg, 85/85/100/75/130/135/135 deg/s,
     320/320/176/176/110/40/40 N m. The flange (D-H frame 7) carries a fixed joint
     `iiwa_ft_sensor` to a light tool body `iiwa_tool` (mass 0.01 kg), the wrist
     force/torque sensor. Visuals are primitives on the D-H offsets (no meshes): orange
     cylinders for links with an offset, grey spheres and axles at the hinge joints. -->
<robot name="iiwa14">
  <link name="iiwa_link_0">
    <inertial>
      <origin xyz="-0.1 0 0.07" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/>
    </inertial>
    <visual name="base">
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.08"/></geometry>
      <material name="base_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="320" velocity="1.4835298642"/>
  </joint>
  <transmission name="iiwa_tran_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_1"/>
    <actuator name="iiwa_motor_1"/>
  </transmission>
  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 -0.03 0.2775" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.09" iyz="0" izz="0.02"/>
    </inertial>
    <visual name="link1">
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.36"/></geometry>
      <material name="link1_color"><color rgba="0.96 0.45 0.05 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.36" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="320" velocity="1.4835298642"/>
  </joint>
  <transmission name="iiwa_tran_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_2"/>
    <actuator name="iiwa_motor_2"/>
  </transmission>
  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="-0.0003 -0.059 0.042" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.044"/>
    </inertial>
    <visual name="joint2">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="joint2_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
    <visual name="axle2">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.049" length="0.161"/></geometry>
      <material name="axle2_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="176" velocity="1.74532925199"/>
  </joint>
  <transmission name="iiwa_tran_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_3"/>
    <actuator name="iiwa_motor_3"/>
  </transmission>
  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0.03 0.3345" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.01"/>
    </inertial>
    <visual name="link3">
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.42"/></geometry>
      <material name="link3_color"><color rgba="0.96 0.45 0.05 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.42" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="176" velocity="1.308996939"/>
  </joint>
  <transmission name="iiwa_tran_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_4"/>
    <actuator name="iiwa_motor_4"/>
  </transmission>
  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 0.067 0.034" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.029"/>
    </inertial>
    <visual name="joint4">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
      <material name="joint4_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
    <visual name="axle4">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0455" length="0.1495"/></geometry>
      <material name="axle4_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="110" velocity="2.26892802759"/>
  </joint>
  <transmission name="iiwa_tran_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_5"/>
    <actuator name="iiwa_motor_5"/>
  </transmission>
  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="-0.0001 -0.021 0.2605" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.005"/>
    </inertial>
    <visual name="link5">
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.4"/></geometry>
      <material name="link5_color"><color rgba="0.96 0.45 0.05 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.4" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="40" velocity="2.35619449019"/>
  </joint>
  <transmission name="iiwa_tran_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_6"/>
    <actuator name="iiwa_motor_6"/>
  </transmission>
  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 -0.0006 0.0004" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.0036" iyz="0" izz="0.0047"/>
    </inertial>
    <visual name="joint6">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="joint6_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
    <visual name="axle6">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.042" length="0.138"/></geometry>
      <material name="axle6_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0 0" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05432619099" upper="3.05432619099" effort="40" velocity="2.35619449019"/>
  </joint>
  <transmission name="iiwa_tran_7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_7"/>
    <actuator name="iiwa_motor_7"/>
  </transmission>
  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.101" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual name="link7">
      <origin xyz="0 0 0.043" rpy="0 0 0"/>
      <geometry><cylinder radius="0.042" length="0.086"/></geometry>
      <material name="link7_color"><color rgba="0.96 0.45 0.05 1"/></material>
    </visual>
    <visual name="ft_sensor">
      <origin xyz="0 0 0.101" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
      <material name="ft_sensor_color"><color rgba="0.3 0.3 0.33 1"/></material>
    </visual>
  </link>
  <joint name="iiwa_ft_sensor" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_tool"/>
    <origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_tool">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
    <visual name="tool_plate">
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><box size="0.09 0.09 0.01"/></geometry>
      <material name="tool_plate_color"><color rgba="0.78 0.78 0.8 1"/></material>
    </visual>
  </link>
</robot>
