<!--
  emosim humanoid: a 1.75 m, 70 kg human built for this project, one body per segment of the
  26-point Xsens skeleton (emosim.constants.JOINT_NAMES), one keypoint site ("kp_*") per point.

  Canonical pose (qpos0): standing, facing +X, left = +Y, Z up, arms hanging with palms facing
  the thighs; the toe keypoints (ball of the foot) lie on the floor (z = 0) and the ankles 8 cm up.

  Segment masses, centre-of-mass positions and radii of gyration:
    P. de Leva (1996), "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
    Journal of Biomechanics 29(9):1223-1230, Table 4 (male). Radii are given as fractions of the
    segment length (sagittal, transverse, longitudinal) and applied here about x, y, z.
    The trunk centres of mass sit 2-3 cm anterior to the spinal keypoints (the viscera are in
    front of the spine), which also puts the whole-body centre of mass over the mid-foot.
    Head + neck (6.94 %) is split 0.81 kg neck / rest head; 0.5 kg per clavicle comes out of the
    upper trunk; the foot (1.37 %) is split foot 1.22 % / toes 0.15 %.

  Joint ranges (degrees) follow adult range-of-motion norms: American Academy of Orthopaedic
  Surgeons (1965) "Joint motion: method of measuring and recording", and Soucie et al. (2011),
  Haemophilia 17:500-507; the trunk's range is split between the lumbar and thorax joints.
  Ankle dorsiflexion goes to 40 deg, the weight-bearing (lunge) range (Bennell et al. 1998, Aust. J.
  Physiother. 44:175-180), not the 20 deg of the non-weight-bearing goniometry tables: a flat
  stance foot under a forward-leaning shank needs it.
  Every hinge's positive direction is anatomical (flexion, abduction, internal rotation,
  elevation, protraction, dorsiflexion, inversion, toe extension) on both sides.

  Actuators are PD position servos (kp on the actuator, damping on the joint) per joint group,
  sized so qpos0 holds under gravity with the root free, and so that plain PD tracking (no balance
  control) holds a retargeted standing clip up (issue 5), for the synthetic subjects' sizes too:
  under a forward-leaning (sad) posture the trunk, legs and ankles still give 0.5-1.2 deg each,
  which carries the centre of mass 2-3.5 cm in front of the reference, near the toe joints; the
  toes are stiff (2000 N m/rad, 150 N m) so the toe boxes stay part of the support polygon
  instead of folding under that load. With 1000 N m/rad legs and trunk and 40 N m/rad toes the
  same clips tipped forward over the toes within 1-3 s.
  Only the floor collides with the body (contype/conaffinity): self-collision is left to the
  reference motion, which comes from a real performer. Contacts have a 5 ms time constant
  (2.5 physics steps): at 10 ms the toe boxes of a walking body sank 13-15 mm into the floor
  under push-off loads of 2-4 body weights; at 5 ms they sink 7-8 mm (issue 12).
-->
<mujoco model="emosim_humanoid">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" iterations="50" solver="Newton"/>
  <size memory="10M"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <material name="body" rgba="0.8 0.6 0.45 1"/>
    <material name="foot" rgba="0.3 0.3 0.35 1"/>
  </asset>

  <default>
    <joint type="hinge" limited="true" solreflimit="0.02 1"/>
    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.02 0.002" solref="0.005 1" solimp="0.9 0.95 0.001"/>
    <position ctrllimited="false" forcelimited="true"/>
    <default class="limb">
      <geom material="body" contype="1" conaffinity="0"/>
    </default>
    <default class="foot">
      <geom material="foot" contype="1" conaffinity="0" friction="1.0 0.02 0.002"/>
    </default>
    <default class="keypoint">
      <site type="sphere" size="0.015" rgba="1 0.2 0.2 0.6" group="3"/>
    </default>
    <default class="touch">
      <site type="box" rgba="0.2 1 0.2 0.3" group="4"/>
    </default>
    <default class="spine">
      <joint damping="150" armature="0.05"/>
      <position kp="5000" forcerange="-400 400"/>
    </default>
    <default class="neck">
      <joint damping="20" armature="0.02"/>
      <position kp="400" forcerange="-50 50"/>
    </default>
    <default class="clavicle">
      <joint damping="8" armature="0.02"/>
      <position kp="120" forcerange="-60 60"/>
    </default>
    <default class="shoulder">
      <joint damping="10" armature="0.02"/>
      <position kp="150" forcerange="-100 100"/>
    </default>
    <default class="elbow">
      <joint damping="8" armature="0.02"/>
      <position kp="100" forcerange="-60 60"/>
    </default>
    <default class="wrist">
      <joint damping="2" armature="0.01"/>
      <position kp="30" forcerange="-20 20"/>
    </default>
    <default class="hip">
      <joint damping="120" armature="0.05"/>
      <position kp="3500" forcerange="-400 400"/>
    </default>
    <default class="knee">
      <joint damping="120" armature="0.05"/>
      <position kp="3500" forcerange="-400 400"/>
    </default>
    <default class="ankle">
      <joint damping="80" armature="0.03"/>
      <position kp="5000" forcerange="-300 300"/>
    </default>
    <default class="toe">
      <joint damping="20" armature="0.01"/>
      <position kp="2000" forcerange="-150 150"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1"/>
    <body name="pelvis" pos="0 0 0.95">
      <freejoint name="root"/>
      <inertial pos="0.02 0 0" mass="7.819" diaginertia="0.06278 0.05039 0.05719"/>
      <geom name="pelvis" class="limb" type="capsule" size="0.09 0.06" pos="0 0 0" quat="0.7071068 0.7071068 0 0"/>
      <site name="kp_pelvis" class="keypoint" pos="0 0 0"/>
      <camera name="track" mode="trackcom" pos="0.6 -3.2 0.25" xyaxes="0.983 0.184 0 0 0 1"/>
      <body name="lumbar" pos="0 0 0.09">
        <inertial pos="0.03 0 0.1" mass="11.43" diaginertia="0.1233 0.07787 0.1163"/>
        <joint name="lumbar_flexion" class="spine" axis="0 1 0" range="-25 50"/>
        <joint name="lumbar_lateral" class="spine" axis="1 0 0" range="-25 25"/>
        <joint name="lumbar_rotation" class="spine" axis="0 0 1" range="-20 20"/>
        <geom name="lumbar" class="limb" type="capsule" size="0.085 0.05" pos="0 0 0.1" quat="0.7071068 0.7071068 0 0"/>
        <site name="kp_l5" class="keypoint" pos="0 0 0"/>
        <site name="kp_l3" class="keypoint" pos="0 0 0.1"/>
        <body name="thorax" pos="0 0 0.20">
          <inertial pos="0.03 0 0.12" mass="10.17" diaginertia="0.1519 0.06109 0.1287"/>
          <joint name="thorax_flexion" class="spine" axis="0 1 0" range="-20 35"/>
          <joint name="thorax_lateral" class="spine" axis="1 0 0" range="-20 20"/>
          <joint name="thorax_rotation" class="spine" axis="0 0 1" range="-35 35"/>
          <geom name="thorax" class="limb" type="capsule" size="0.10 0.07" pos="0 0 0.14" quat="0.7071068 0.7071068 0 0"/>
          <site name="kp_t12" class="keypoint" pos="0 0 0"/>
          <site name="kp_t8" class="keypoint" pos="0 0 0.11"/>
          <body name="neck" pos="0 0 0.28">
            <inertial pos="0 0 0.05" mass="0.81" diaginertia="0.000729 0.000729 0.000729"/>
            <joint name="neck_flexion" class="neck" axis="0 1 0" range="-60 50"/>
            <joint name="neck_lateral" class="neck" axis="1 0 0" range="-45 45"/>
            <joint name="neck_rotation" class="neck" axis="0 0 1" range="-80 80"/>
            <geom name="neck" class="limb" type="capsule" size="0.045 0.04" pos="0 0 0.05"/>
            <site name="kp_neck" class="keypoint" pos="0 0 0"/>
            <body name="head" pos="0 0 0.10">
              <inertial pos="0.01 0 0.06" mass="4.048" diaginertia="0.0313 0.03377 0.02325"/>
              <joint name="head_flexion" class="neck" axis="0 1 0" range="-30 30"/>
              <geom name="head" class="limb" type="sphere" size="0.095" pos="0.01 0 0.065"/>
              <site name="kp_head" class="keypoint" pos="0 0 0"/>
              <site name="kp_head_top" class="keypoint" pos="0 0 0.13"/>
            </body>
          </body>
          <body name="right_clavicle" pos="0 -0.02 0.20">
            <inertial pos="0 -0.08 0" mass="0.5" diaginertia="0.001152 0.001152 0.000128"/>
            <joint name="right_clavicle_elevation" class="clavicle" axis="1 0 0" range="-10 40"/>
            <joint name="right_clavicle_protraction" class="clavicle" axis="0 0 1" range="-25 25"/>
            <geom name="right_clavicle" class="limb" type="capsule" size="0.03" fromto="0 0 0 0 -0.14 0"/>
            <site name="kp_right_shoulder" class="keypoint" pos="0 0 0"/>
            <body name="right_upper_arm" pos="0 -0.16 0">
              <inertial pos="0 0 -0.1674" mass="1.897" diaginertia="0.01296 0.01154 0.003983"/>
              <joint name="right_shoulder_flexion" class="shoulder" axis="0 -1 0" range="-60 180"/>
              <joint name="right_shoulder_abduction" class="shoulder" axis="1 0 0" range="-30 180"/>
              <joint name="right_shoulder_rotation" class="shoulder" axis="0 0 1" range="-90 70"/>
              <geom name="right_upper_arm" class="limb" type="capsule" size="0.045 0.1" pos="0 0 -0.145"/>
              <site name="kp_right_upper_arm" class="keypoint" pos="0 0 0"/>
              <body name="right_forearm" pos="0 0 -0.29">
                <inertial pos="0 0 -0.1143" mass="1.134" diaginertia="0.005399 0.004977 0.001038"/>
                <joint name="right_elbow_flexion" class="elbow" axis="0 -1 0" range="-2 150"/>
                <geom name="right_forearm" class="limb" type="capsule" size="0.035 0.095" pos="0 0 -0.125"/>
                <site name="kp_right_forearm" class="keypoint" pos="0 0 0"/>
                <body name="right_hand" pos="0 0 -0.25">
                  <inertial pos="0 0 -0.072" mass="0.427" diaginertia="0.005456 0.003641 0.002225"/>
                  <joint name="right_wrist_flexion" class="wrist" axis="1 0 0" range="-70 80"/>
                  <joint name="right_wrist_deviation" class="wrist" axis="0 -1 0" range="-30 20"/>
                  <geom name="right_hand" class="limb" type="box" size="0.02 0.04 0.08" pos="0 0 -0.09"/>
                  <site name="kp_right_hand" class="keypoint" pos="0 0 0"/>
                  <site name="kp_right_hand_tip" class="keypoint" pos="0 0 -0.18"/>
                </body>
              </body>
            </body>
          </body>
          <body name="left_clavicle" pos="0 0.02 0.20">
            <inertial pos="0 0.08 0" mass="0.5" diaginertia="0.001152 0.001152 0.000128"/>
            <joint name="left_clavicle_elevation" class="clavicle" axis="-1 0 0" range="-10 40"/>
            <joint name="left_clavicle_protraction" class="clavicle" axis="0 0 -1" range="-25 25"/>
            <geom name="left_clavicle" class="limb" type="capsule" size="0.03" fromto="0 0 0 0 0.14 0"/>
            <site name="kp_left_shoulder" class="keypoint" pos="0 0 0"/>
            <body name="left_upper_arm" pos="0 0.16 0">
              <inertial pos="0 0 -0.1674" mass="1.897" diaginertia="0.01296 0.01154 0.003983"/>
              <joint name="left_shoulder_flexion" class="shoulder" axis="0 -1 0" range="-60 180"/>
              <joint name="left_shoulder_abduction" class="shoulder" axis="-1 0 0" range="-30 180"/>
              <joint name="left_shoulder_rotation" class="shoulder" axis="0 0 -1" range="-90 70"/>
              <geom name="left_upper_arm" class="limb" type="capsule" size="0.045 0.1" pos="0 0 -0.145"/>
              <site name="kp_left_upper_arm" class="keypoint" pos="0 0 0"/>
              <body name="left_forearm" pos="0 0 -0.29">
                <inertial pos="0 0 -0.1143" mass="1.134" diaginertia="0.005399 0.004977 0.001038"/>
                <joint name="left_elbow_flexion" class="elbow" axis="0 -1 0" range="-2 150"/>
                <geom name="left_forearm" class="limb" type="capsule" size="0.035 0.095" pos="0 0 -0.125"/>
                <site name="kp_left_forearm" class="keypoint" pos="0 0 0"/>
                <body name="left_hand" pos="0 0 -0.25">
                  <inertial pos="0 0 -0.072" mass="0.427" diaginertia="0.005456 0.003641 0.002225"/>
                  <joint name="left_wrist_flexion" class="wrist" axis="-1 0 0" range="-70 80"/>
                  <joint name="left_wrist_deviation" class="wrist" axis="0 -1 0" range="-30 20"/>
                  <geom name="left_hand" class="limb" type="box" size="0.02 0.04 0.08" pos="0 0 -0.09"/>
                  <site name="kp_left_hand" class="keypoint" pos="0 0 0"/>
                  <site name="kp_left_hand_tip" class="keypoint" pos="0 0 -0.18"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.09 -0.07">
        <inertial pos="0 0 -0.172" mass="9.912" diaginertia="0.1893 0.1893 0.03882"/>
        <joint name="right_hip_flexion" class="hip" axis="0 -1 0" range="-30 120"/>
        <joint name="right_hip_abduction" class="hip" axis="1 0 0" range="-30 45"/>
        <joint name="right_hip_rotation" class="hip" axis="0 0 1" range="-45 40"/>
        <geom name="right_thigh" class="limb" type="capsule" size="0.065 0.15" pos="0 0 -0.2"/>
        <site name="kp_right_upper_leg" class="keypoint" pos="0 0 0"/>
        <body name="right_shank" pos="0 0 -0.42">
          <inertial pos="0 0 -0.1694" mass="3.031" diaginertia="0.02846 0.02714 0.004643"/>
          <joint name="right_knee_flexion" class="knee" axis="0 1 0" range="-2 150"/>
          <geom name="right_shank" class="limb" type="capsule" size="0.05 0.14" pos="0 0 -0.19"/>
          <site name="kp_right_lower_leg" class="keypoint" pos="0 0 0"/>
          <body name="right_foot" pos="0 0 -0.38">
            <inertial pos="0.045 0 -0.05" mass="0.854" diaginertia="0.003813 0.003465 0.0008877"/>
            <joint name="right_ankle_dorsiflexion" class="ankle" axis="0 -1 0" range="-50 40"/>
            <joint name="right_ankle_inversion" class="ankle" axis="1 0 0" range="-25 35"/>
            <geom name="right_foot" class="foot" type="box" size="0.105 0.045 0.025" pos="0.045 0 -0.055"/>
            <site name="kp_right_foot" class="keypoint" pos="0 0 0"/>
            <site name="right_foot_sole" class="touch" size="0.106 0.046 0.012" pos="0.045 0 -0.07"/>
            <body name="right_toe" pos="0.15 0 -0.05">
              <inertial pos="0.03 0 -0.015" mass="0.105" diaginertia="3.402e-05 3.402e-05 3.402e-05"/>
              <joint name="right_toe_extension" class="toe" axis="0 -1 0" range="-40 70"/>
              <geom name="right_toe" class="foot" type="box" size="0.03 0.045 0.015" pos="0.03 0 -0.015"/>
              <site name="kp_right_toe" class="keypoint" pos="0 0 -0.03"/>
              <site name="right_toe_sole" class="touch" size="0.031 0.046 0.012" pos="0.03 0 -0.02"/>
            </body>
          </body>
        </body>
      </body>
      <body name="left_thigh" pos="0 0.09 -0.07">
        <inertial pos="0 0 -0.172" mass="9.912" diaginertia="0.1893 0.1893 0.03882"/>
        <joint name="left_hip_flexion" class="hip" axis="0 -1 0" range="-30 120"/>
        <joint name="left_hip_abduction" class="hip" axis="-1 0 0" range="-30 45"/>
        <joint name="left_hip_rotation" class="hip" axis="0 0 -1" range="-45 40"/>
        <geom name="left_thigh" class="limb" type="capsule" size="0.065 0.15" pos="0 0 -0.2"/>
        <site name="kp_left_upper_leg" class="keypoint" pos="0 0 0"/>
        <body name="left_shank" pos="0 0 -0.42">
          <inertial pos="0 0 -0.1694" mass="3.031" diaginertia="0.02846 0.02714 0.004643"/>
          <joint name="left_knee_flexion" class="knee" axis="0 1 0" range="-2 150"/>
          <geom name="left_shank" class="limb" type="capsule" size="0.05 0.14" pos="0 0 -0.19"/>
          <site name="kp_left_lower_leg" class="keypoint" pos="0 0 0"/>
          <body name="left_foot" pos="0 0 -0.38">
            <inertial pos="0.045 0 -0.05" mass="0.854" diaginertia="0.003813 0.003465 0.0008877"/>
            <joint name="left_ankle_dorsiflexion" class="ankle" axis="0 -1 0" range="-50 40"/>
            <joint name="left_ankle_inversion" class="ankle" axis="-1 0 0" range="-25 35"/>
            <geom name="left_foot" class="foot" type="box" size="0.105 0.045 0.025" pos="0.045 0 -0.055"/>
            <site name="kp_left_foot" class="keypoint" pos="0 0 0"/>
            <site name="left_foot_sole" class="touch" size="0.106 0.046 0.012" pos="0.045 0 -0.07"/>
            <body name="left_toe" pos="0.15 0 -0.05">
              <inertial pos="0.03 0 -0.015" mass="0.105" diaginertia="3.402e-05 3.402e-05 3.402e-05"/>
              <joint name="left_toe_extension" class="toe" axis="0 -1 0" range="-40 70"/>
              <geom name="left_toe" class="foot" type="box" size="0.03 0.045 0.015" pos="0.03 0 -0.015"/>
              <site name="kp_left_toe" class="keypoint" pos="0 0 -0.03"/>
              <site name="left_toe_sole" class="touch" size="0.031 0.046 0.012" pos="0.03 0 -0.02"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="act_lumbar_flexion" class="spine" joint="lumbar_flexion"/>
    <position name="act_lumbar_lateral" class="spine" joint="lumbar_lateral"/>
    <position name="act_lumbar_rotation" class="spine" joint="lumbar_rotation"/>
    <position name="act_thorax_flexion" class="spine" joint="thorax_flexion"/>
    <position name="act_thorax_lateral" class="spine" joint="thorax_lateral"/>
    <position name="act_thorax_rotation" class="spine" joint="thorax_rotation"/>
    <position name="act_neck_flexion" class="neck" joint="neck_flexion"/>
    <position name="act_neck_lateral" class="neck" joint="neck_lateral"/>
    <position name="act_neck_rotation" class="neck" joint="neck_rotation"/>
    <position name="act_head_flexion" class="neck" joint="head_flexion"/>
    <position name="act_right_clavicle_elevation" class="clavicle" joint="right_clavicle_elevation"/>
    <position name="act_right_clavicle_protraction" class="clavicle" joint="right_clavicle_protraction"/>
    <position name="act_right_shoulder_flexion" class="shoulder" joint="right_shoulder_flexion"/>
    <position name="act_right_shoulder_abduction" class="shoulder" joint="right_shoulder_abduction"/>
    <position name="act_right_shoulder_rotation" class="shoulder" joint="right_shoulder_rotation"/>
    <position name="act_right_elbow_flexion" class="elbow" joint="right_elbow_flexion"/>
    <position name="act_right_wrist_flexion" class="wrist" joint="right_wrist_flexion"/>
    <position name="act_right_wrist_deviation" class="wrist" joint="right_wrist_deviation"/>
    <position name="act_left_clavicle_elevation" class="clavicle" joint="left_clavicle_elevation"/>
    <position name="act_left_clavicle_protraction" class="clavicle" joint="left_clavicle_protraction"/>
    <position name="act_left_shoulder_flexion" class="shoulder" joint="left_shoulder_flexion"/>
    <position name="act_left_shoulder_abduction" class="shoulder" joint="left_shoulder_abduction"/>
    <position name="act_left_shoulder_rotation" class="shoulder" joint="left_shoulder_rotation"/>
    <position name="act_left_elbow_flexion" class="elbow" joint="left_elbow_flexion"/>
    <position name="act_left_wrist_flexion" class="wrist" joint="left_wrist_flexion"/>
    <position name="act_left_wrist_deviation" class="wrist" joint="left_wrist_deviation"/>
    <position name="act_right_hip_flexion" class="hip" joint="right_hip_flexion"/>
    <position name="act_right_hip_abduction" class="hip" joint="right_hip_abduction"/>
    <position name="act_right_hip_rotation" class="hip" joint="right_hip_rotation"/>
    <position name="act_right_knee_flexion" class="knee" joint="right_knee_flexion"/>
    <position name="act_right_ankle_dorsiflexion" class="ankle" joint="right_ankle_dorsiflexion"/>
    <position name="act_right_ankle_inversion" class="ankle" joint="right_ankle_inversion"/>
    <position name="act_right_toe_extension" class="toe" joint="right_toe_extension"/>
    <position name="act_left_hip_flexion" class="hip" joint="left_hip_flexion"/>
    <position name="act_left_hip_abduction" class="hip" joint="left_hip_abduction"/>
    <position name="act_left_hip_rotation" class="hip" joint="left_hip_rotation"/>
    <position name="act_left_knee_flexion" class="knee" joint="left_knee_flexion"/>
    <position name="act_left_ankle_dorsiflexion" class="ankle" joint="left_ankle_dorsiflexion"/>
    <position name="act_left_ankle_inversion" class="ankle" joint="left_ankle_inversion"/>
    <position name="act_left_toe_extension" class="toe" joint="left_toe_extension"/>
  </actuator>

  <sensor>
    <touch name="touch_right_foot" site="right_foot_sole"/>
    <touch name="touch_right_toe" site="right_toe_sole"/>
    <touch name="touch_left_foot" site="left_foot_sole"/>
    <touch name="touch_left_toe" site="left_toe_sole"/>
  </sensor>
</mujoco>
