<?xml version="1.0"?>
<!-- musclesim default jumper: planar four-segment skeleton (foot, shank, thigh, HAT) of
     Pandy, Anderson & Hull (1992), with the substitute data set of assets/README.md:
     masses, COM and Iyy from Winter (Table 4.1) for a 1.83 m, 78 kg subject (legs lumped: foot,
     shank and thigh carry both legs); joint centres from OpenSim gait10dof18musc scaled 1.83/1.80.
     Frames: x anterior, z superior, y = every joint axis. Each link frame sits at its parent joint.
     Ixx = Izz = Iyy (they do not enter planar motion). Visual geometry is for the replay only. -->
<robot name="jumper">
  <link name="ground"/>
  <link name="foot">
    <inertial>
      <origin xyz="-0.06610 0.00000 0.02234" rpy="0 0 0"/>
      <mass value="2.262"/>
      <inertia ixx="0.00994" ixy="0" ixz="0" iyy="0.00994" iyz="0" izz="0.00994"/>
    </inertial>
    <visual name="foot_sole">
      <origin xyz="-0.09089 0.00000 0.00000" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.02" length="0.18178"/></geometry>
      <material name="foot_sole_mat"><color rgba="0.55 0.55 0.60 1"/></material>
    </visual>
    <visual name="foot_heel">
      <origin xyz="-0.15699 0.00000 0.02234" rpy="0 0.837335 0"/>
      <geometry><cylinder radius="0.018" length="0.06674"/></geometry>
      <material name="foot_heel_mat"><color rgba="0.55 0.55 0.60 1"/></material>
    </visual>
    <visual name="foot_instep">
      <origin xyz="-0.06610 0.00000 0.02234" rpy="0 1.896717 0"/>
      <geometry><cylinder radius="0.018" length="0.13955"/></geometry>
      <material name="foot_instep_mat"><color rgba="0.55 0.55 0.60 1"/></material>
    </visual>
  </link>
  <joint name="mtp" type="revolute">
    <parent link="ground"/>
    <child link="foot"/>
    <origin xyz="0.00000 0.00000 0.00000" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- Range of q_mtp = heel rise about the toe (= metatarsophalangeal extension, weight-bearing).
         Upper +80 deg: MTP extension, normative tables give 70-80 deg (AAOS, Joint Motion: Method of
         Measuring and Recording, 1965: great toe 70; other clinical tables 0-80).
         Lower -3 deg is not anatomical: the heel spring's working band below the flat foot (heel
         9.5 mm into the floor, of the order of the heel fat pad's compression under body-weight
         loads); standing sits at -0.16 deg. -->
    <limit lower="-0.052360" upper="1.396263" effort="10000" velocity="100"/>
  </joint>
  <link name="shank">
    <inertial>
      <origin xyz="-0.00299 0.00000 0.23982" rpy="0 0 0"/>
      <mass value="7.254"/>
      <inertia ixx="0.11838" ixy="0" ixz="0" iyy="0.11838" iyz="0" izz="0.11838"/>
    </inertial>
    <visual name="shank_bone">
      <origin xyz="-0.00264 0.00000 0.21148" rpy="0 -0.012459 0"/>
      <geometry><cylinder radius="0.035" length="0.42299"/></geometry>
      <material name="shank_bone_mat"><color rgba="0.80 0.75 0.65 1"/></material>
    </visual>
  </link>
  <joint name="ankle" type="revolute">
    <parent link="foot"/>
    <child link="shank"/>
    <origin xyz="-0.13220 0.00000 0.04468" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- Range of q_ankle = dorsiflexion (OpenSim ankle_angle_r). Lower -50 deg: plantarflexion
         50 deg (AAOS 1965, non-weight-bearing). Upper +40 deg: weight-bearing dorsiflexion; the
         weight-bearing lunge test gives about 35-45 deg (e.g. Bennell et al. 1998,
         Aust J Physiother 44:175-180) against 20 deg unloaded (AAOS 1965). A jump loads
         the ankle in dorsiflexion, so the weight-bearing value. -->
    <limit lower="-0.872665" upper="0.698132" effort="10000" velocity="100"/>
  </joint>
  <link name="thigh">
    <inertial>
      <origin xyz="0.00617 0.00000 0.23560" rpy="0 0 0"/>
      <mass value="15.6"/>
      <inertia ixx="0.28121" ixy="0" ixz="0" iyy="0.28121" iyz="0" izz="0.28121"/>
    </inertial>
    <visual name="thigh_bone">
      <origin xyz="0.00545 0.00000 0.20777" rpy="0 0.026201 0"/>
      <geometry><cylinder radius="0.05" length="0.41567"/></geometry>
      <material name="thigh_bone_mat"><color rgba="0.80 0.75 0.65 1"/></material>
    </visual>
  </link>
  <joint name="knee" type="revolute">
    <parent link="shank"/>
    <child link="thigh"/>
    <origin xyz="-0.00527 0.00000 0.42296" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- Range of q_knee = extension, flexion negative (OpenSim knee_angle_r). Lower -140 deg: knee
         flexion, normative 135-140 deg (AAOS 1965: 135; Soucie et al. 2011, Haemophilia
         17:500-507, healthy adults: about 140). Upper 0: no hyperextension (Pandy, Anderson & Hull
         1992: a path constraint during ground contact). -->
    <limit lower="-2.443461" upper="0.000000" effort="10000" velocity="100"/>
  </joint>
  <link name="hat">
    <inertial>
      <origin xyz="0.00000 0.00000 0.32993" rpy="0 0 0"/>
      <mass value="52.884"/>
      <inertia ixx="3.61389" ixy="0" ixz="0" iyy="3.61389" iyz="0" izz="3.61389"/>
    </inertial>
    <visual name="hat_trunk">
      <origin xyz="0.00000 0.00000 0.26352" rpy="0 0.000000 0"/>
      <geometry><cylinder radius="0.11" length="0.52704"/></geometry>
      <material name="hat_trunk_mat"><color rgba="0.70 0.72 0.80 1"/></material>
    </visual>
    <visual name="hat_head">
      <origin xyz="0 0 0.64" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
      <material name="hat_head_mat"><color rgba="0.70 0.72 0.80 1"/></material>
    </visual>
  </link>
  <joint name="hip" type="revolute">
    <parent link="thigh"/>
    <child link="hat"/>
    <origin xyz="0.01089 0.00000 0.41553" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- Range of q_hip = flexion (OpenSim hip_flexion_r). Upper +120 deg: hip flexion with the
         knee flexed (AAOS 1965: 120; other normative tables 120-125). Lower 0: no hip
         hyperextension (Pandy, Anderson & Hull 1992: a path constraint during ground contact; the
         anatomical extension range of 10-30 deg is not used by a jump). Not weight-bearing
         values: the passive hip range does not grow under load. -->
    <limit lower="0.000000" upper="2.094395" effort="10000" velocity="100"/>
  </joint>
</robot>
