<?xml version="1.0"?>
<!--
  AgileX NERO 7-DoF arm, authored by the ctcs project from the vendor's public figures
  (joint chain, limits and link inertials as published in the vendor URDF files and the
  SDK's modified-DH table). No official model ships in any package this project can use.

  ESTIMATED values are marked ESTIMATED on the element they belong to:
  * off-diagonal inertia terms: not published, set to 0 (ESTIMATED);
  * link7 inertia: published as negligible, set to 1e-7 kg·m² (ESTIMATED);
  * flange_link inertia: a 0.0477 kg disc of radius 0.03 m, 0.01 m thick (ESTIMATED);
  * joint speed limits: no public figure, 3 rad/s on every joint (ESTIMATED);
  * collision geometry: no public figure; a cylinder of radius 0.04 m along the upper arm
    (link2, shoulder to elbow) and the forearm (link4, elbow to wrist), used only for the
    candidates' clearance from the scene's solids (ESTIMATED);
  * torque limits: MIT-mode ranges of firmware <= 1.10 (J1-J2 24 N·m, J3-J4 18 N·m,
    J5-J7 8 N·m), taken as the continuous drive limits (ESTIMATED as continuous).
  Units: metres, radians, kilograms, kg·m², N·m, rad/s.
-->
<robot name="nero">
  <link name="nero_base_link">
    <inertial>
      <origin xyz="-0.003195 -0.0000547 0.043218" rpy="0 0 0"/>
      <mass value="1.06458"/>
      <!-- off-diagonal terms ESTIMATED (0) -->
      <inertia ixx="0.0010266" ixy="0" ixz="0" iyy="0.0011440" iyz="0" izz="0.00090873"/>
    </inertial>
  </link>

  <joint name="nero_joint1" type="revolute">
    <origin xyz="0 0 0.138" rpy="0 0 0"/>
    <parent link="nero_base_link"/>
    <child link="nero_link1"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-2.70526" upper="2.70526" effort="24" velocity="3.0"/>
  </joint>
  <link name="nero_link1">
    <inertial>
      <origin xyz="-0.000768 -0.0000572 -0.006864" rpy="0 0 0"/>
      <mass value="0.76711"/>
      <inertia ixx="0.00066690" ixy="0" ixz="0" iyy="0.00054501" iyz="0" izz="0.00051509"/>
    </inertial>
  </link>

  <joint name="nero_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963 3.1415926 0"/>
    <parent link="nero_link1"/>
    <child link="nero_link2"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-1.74" upper="1.74" effort="24" velocity="3.0"/>
  </joint>
  <link name="nero_link2">
    <inertial>
      <origin xyz="0.000797 -0.078903 0.001118" rpy="0 0 0"/>
      <mass value="0.69382"/>
      <inertia ixx="0.0020109" ixy="0" ixz="0" iyy="0.00063544" iyz="0" izz="0.0018194"/>
    </inertial>
    <!-- ESTIMATED: clearance only (not in the dynamics, not in the twin) -->
    <collision>
      <origin xyz="0 -0.155 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.04" length="0.31"/></geometry>
    </collision>
  </link>

  <joint name="nero_joint3" type="revolute">
    <origin xyz="0 -0.31 0" rpy="-1.5707963 0 3.1415927"/>
    <parent link="nero_link2"/>
    <child link="nero_link3"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-2.75" upper="2.75" effort="18" velocity="3.0"/>
  </joint>
  <link name="nero_link3">
    <inertial>
      <origin xyz="0.000145 -0.001214 -0.048611" rpy="0 0 0"/>
      <mass value="0.67247"/>
      <inertia ixx="0.0034323" ixy="0" ixz="0" iyy="0.0033866" iyz="0" izz="0.00028854"/>
    </inertial>
  </link>

  <joint name="nero_joint4" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963 0 3.1415927"/>
    <parent link="nero_link3"/>
    <child link="nero_link4"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-1.01" upper="2.14" effort="18" velocity="3.0"/>
  </joint>
  <link name="nero_link4">
    <inertial>
      <origin xyz="-0.000313 -0.056752 0.000761" rpy="0 0 0"/>
      <mass value="0.48451"/>
      <inertia ixx="0.00050387" ixy="0" ixz="0" iyy="0.00023502" iyz="0" izz="0.00040150"/>
    </inertial>
    <!-- ESTIMATED: clearance only (not in the dynamics, not in the twin) -->
    <collision>
      <origin xyz="0 -0.135005 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.04" length="0.27001"/></geometry>
    </collision>
  </link>

  <joint name="nero_joint5" type="revolute">
    <origin xyz="0 -0.27001 0" rpy="1.5707963 -1.5707963 0"/>
    <parent link="nero_link4"/>
    <child link="nero_link5"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-2.75" upper="2.75" effort="8" velocity="3.0"/>
  </joint>
  <link name="nero_link5">
    <inertial>
      <origin xyz="0.002656 0.002012 -0.116209" rpy="0 0 0"/>
      <mass value="0.58368"/>
      <inertia ixx="0.00089538" ixy="0" ixz="0" iyy="0.00085866" iyz="0" izz="0.00021775"/>
    </inertial>
  </link>

  <joint name="nero_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963 -1.5707963 0"/>
    <parent link="nero_link5"/>
    <child link="nero_link6"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-0.73" upper="0.95" effort="8" velocity="3.0"/>
  </joint>
  <link name="nero_link6">
    <inertial>
      <origin xyz="0.0000950 0.001078 -0.000191" rpy="0 0 0"/>
      <mass value="0.31404"/>
      <inertia ixx="0.00006027" ixy="0" ixz="0" iyy="0.00004700" iyz="0" izz="0.00005757"/>
    </inertial>
  </link>

  <joint name="nero_joint7" type="revolute">
    <origin xyz="0 -0.0235 0" rpy="1.5707963 0 0"/>
    <parent link="nero_link6"/>
    <child link="nero_link7"/>
    <axis xyz="0 0 1"/>
    <!-- velocity ESTIMATED -->
    <limit lower="-1.5707963" upper="1.5707963" effort="8" velocity="3.0"/>
  </joint>
  <link name="nero_link7">
    <inertial>
      <origin xyz="-0.00014 -0.0001 -0.00275" rpy="0 0 0"/>
      <mass value="0.001"/>
      <!-- inertia ESTIMATED (published as negligible) -->
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
  </link>

  <!-- Tool mounting face; its +z (the tool axis) is link7's +x. -->
  <joint name="nero_flange_joint" type="fixed">
    <origin xyz="0.031 0 -0.0235" rpy="-1.5708 0 -1.5708"/>
    <parent link="nero_link7"/>
    <child link="nero_flange_link"/>
  </joint>
  <link name="nero_flange_link">
    <inertial>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <mass value="0.0477"/>
      <!-- inertia ESTIMATED: disc r = 0.03 m, h = 0.01 m -->
      <inertia ixx="1.1131e-5" ixy="0" ixz="0" iyy="1.1131e-5" iyz="0" izz="2.1465e-5"/>
    </inertial>
  </link>
</robot>
