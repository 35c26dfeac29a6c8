<?xml version="1.0"?>
<!--
  H2bis mobile manipulator: HILARE-type differential-drive platform carrying a 6R GT6A-like arm,
  a wrist 6-axis force/torque sensor and a pen. The single model file of DESIGN §5, read by both
  the PyBullet twin (sim/) and the Pinocchio model (codels/control/).

  Numbers are the plausible defaults of DESIGN §5 (no public data for H2bis or the GT6A was found);
  each is a parameter of this file. SI units throughout: m, kg, kg m^2, rad, N m, rad/s.

  Frames (right-handed; at q = 0 every frame below is parallel to base_link):
    base_link    origin at the wheel-axle centre, at wheel-axis height, i.e. 0.10 m (the wheel
                 radius) above the ground; x forward, y to the left, z up.
    wheel_*      wheel centres at y = -0.28 (right) and y = +0.28 (left): half axle b = 0.28 m.
                 Both wheel axes are +y, so a positive wheel rate rolls the robot forward:
                   w_right = (v + b*omega) / r,   w_left = (v - b*omega) / r      (EQUATIONS [5])
    caster_*     passive casters (spheres, r = 0.05 m) at x = +0.38 / -0.38, touching the ground.
                 Fixed joints: the twin makes them (almost) frictionless.
    arm mount    top of the pedestal, 0.20 m ahead of the axle centre and 0.45 m above the ground
                 (base_link z = 0.35). The arm base column rises 0.10 m above it to j1.
    link1..link6 link_i is the frame of joint j_i; the joint offsets are along z (arm straight up
                 at q = 0): j1 +0.10 (axis z), j2 +0.20 (y), j3 +0.40 (y), j4 +0.20 (z),
                 j5 +0.20 (y), j6 +0.08 (z).
    ft_sensor    the F/T sensor frame, fixed 0.04 m past j6 along link6 z. PyBullet's joint F/T
                 sensor on ft_sensor_joint reports the wrench on the subtree {ft_sensor, pen_tip}
                 in this frame.
    pen_tip      the pen's writing point, 0.15 m past ft_sensor along z; z points out of the pen.
                 Its collision sphere ends exactly at the frame origin.

  Nominal writing configuration (pen pointing forward, +x of base_link, towards a vertical board):
    q_arm = [0, 0.4, 0.8, 0, pi/2 - 1.2 = 0.3708, 0] rad  (j2 + j3 + j5 = pi/2, wrist away from
    its j4/j6 alignment singularity), pen tip at (1.00, 0, 1.16) m in base_link, i.e. 1.26 m
    above the ground, the pen's z axis along base_link +x.
  (codels/control exports it as NOMINAL_WRITING_Q_ARM.)
-->
<robot name="h2bis">

  <!-- ========================= platform ========================= -->
  <link name="base_link">
    <!-- 120 kg platform box 0.90 x 0.46 x 0.30 m, 0.05 m ground clearance -->
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="120.0"/>
      <inertia ixx="3.016" ixy="0" ixz="0" iyy="9.0" iyz="0" izz="10.216"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><box size="0.90 0.46 0.30"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><box size="0.90 0.46 0.30"/></geometry>
    </collision>
    <!-- pedestal up to the arm mount (base_link z = 0.35, 0.45 m above ground) -->
    <visual>
      <origin xyz="0.20 0 0.30" rpy="0 0 0"/>
      <geometry><box size="0.16 0.16 0.10"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.20 0 0.30" rpy="0 0 0"/>
      <geometry><box size="0.16 0.16 0.10"/></geometry>
    </collision>
    <!-- arm base column, from the mount to j1 -->
    <visual>
      <origin xyz="0.20 0 0.40" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.10"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.20 0 0.40" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.10"/></geometry>
    </collision>
  </link>

  <!-- ========================= wheels ========================= -->
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.28 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="40.0" velocity="15.0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0052667" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.0052667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.10" length="0.04"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.10" length="0.04"/></geometry>
    </collision>
  </link>

  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.28 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="40.0" velocity="15.0"/>
  </joint>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0052667" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.0052667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.10" length="0.04"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.10" length="0.04"/></geometry>
    </collision>
  </link>

  <!-- ========================= casters ========================= -->
  <joint name="caster_front_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_front_link"/>
    <origin xyz="0.38 0 -0.05" rpy="0 0 0"/>
  </joint>
  <link name="caster_front_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>

  <joint name="caster_rear_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_rear_link"/>
    <origin xyz="-0.38 0 -0.05" rpy="0 0 0"/>
  </joint>
  <link name="caster_rear_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>

  <!-- ========================= arm (6R) =========================
       Links are cylinders from their joint to the next one along z; COM at mid-length. -->
  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.20 0 0.45" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150.0" velocity="1.5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.02735" ixy="0" ixz="0" iyy="0.02735" iyz="0" izz="0.0147"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.20"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.20"/></geometry>
    </collision>
  </link>

  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="200.0" velocity="1.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.113867" ixy="0" ixz="0" iyy="0.113867" iyz="0" izz="0.0144"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.40"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.40"/></geometry>
    </collision>
  </link>

  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="100.0" velocity="2.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0158333" ixy="0" ixz="0" iyy="0.0158333" iyz="0" izz="0.005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.20"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.20"/></geometry>
    </collision>
  </link>

  <joint name="j4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="40.0" velocity="3.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00767917" ixy="0" ixz="0" iyy="0.00767917" iyz="0" izz="0.002025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.20"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.20"/></geometry>
    </collision>
  </link>

  <joint name="j5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="30.0" velocity="3.0"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.000933333" ixy="0" ixz="0" iyy="0.000933333" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="20.0" velocity="3.0"/>
  </joint>
  <link name="link6">
    <!-- wrist flange, from j6 to the sensor -->
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000219792" ixy="0" ixz="0" iyy="0.000219792" iyz="0" izz="0.00030625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
    </collision>
  </link>

  <!-- ========================= tool ========================= -->
  <joint name="ft_sensor_joint" type="fixed">
    <parent link="link6"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
  </joint>
  <link name="ft_sensor">
    <!-- 0.3 kg sensor body, 0.03 m thick, beyond the sensor frame -->
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000114375" ixy="0" ixz="0" iyy="0.000114375" iyz="0" izz="0.00018375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.03"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.03"/></geometry>
    </collision>
  </link>

  <joint name="pen_tip_joint" type="fixed">
    <parent link="ft_sensor"/>
    <child link="pen_tip"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
  <link name="pen_tip">
    <!-- 0.1 kg pen, 0.12 m from the sensor body to the tip (frame origin) -->
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0001225" ixy="0" ixz="0" iyy="0.0001225" iyz="0" izz="0.000005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.12"/></geometry>
    </visual>
    <!-- writing point: the sphere's surface passes through the frame origin -->
    <collision>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
  </link>

</robot>
