<!--
  pgmt's Unitree G1 (29 DoF, hardware revision 1.0), primitive geometry only.

  Kinematic and inertial facts (link frames, joint axes and ranges, masses, centres of mass,
  principal inertias) are the published ones of Unitree's g1_29dof_rev_1_0 description
  (unitreerobotics/unitree_ros, robots/g1_description/g1_29dof_rev_1_0.xml; the same numbers as
  mujocolab/mjlab src/mjlab/asset_zoo/robots/unitree_g1/xmls/g1.xml). The body list and its
  depth-first order are the official ones, so per-body arrays written by other tools (mjlab /
  BeyondMimic npz) index the same bodies. Everything else (geometry, classes, sensors, actuator
  layout) is pgmt's own.

  Actuators: one position servo per joint, kp = armature * w^2, kv = 2 * zeta * armature * w with
  w = 2 pi 10 Hz and zeta = 2; the per-joint values live in pgmt/robot/g1.py and a test checks
  that this file carries the same numbers.

  Collision bits: every robot geom that collides has contype=2 conaffinity=1, so it touches
  floor/terrain geoms (contype=1 conaffinity=2) and never another robot geom.
  No floor in this file: pgmt.sim adds it.
-->
<mujoco model="pgmt_g1_29dof">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" solver="Newton" iterations="10"
    ls_iterations="20"/>

  <default>
    <default class="g1">
      <joint damping="0" frictionloss="0"/>
      <site group="5" size="0.01" rgba="1 0 0 1"/>
      <!-- Visual-only shapes: no contacts, no mass. -->
      <default class="vis">
        <geom group="2" contype="0" conaffinity="0" density="0" material="g1_grey"/>
      </default>
      <!-- Collision shapes: robot-vs-ground only; mass comes from the <inertial> elements. -->
      <default class="col">
        <geom group="3" type="capsule" contype="2" conaffinity="1" condim="3" density="0"
          rgba="0.2 0.6 0.2 0.4"/>
        <default class="sole">
          <geom type="capsule" size="0.01" rgba="0.8 0.3 0.1 0.6"/>
        </default>
      </default>
      <!-- Motor groups (reflected rotor inertia as joint armature). Values: pgmt/robot/g1.py. -->
      <default class="m7520_14">
        <joint armature="0.0101775200413"/>
        <position kp="40.1792386368" kv="2.55788977549" forcerange="-88 88"/>
      </default>
      <default class="m7520_22">
        <joint armature="0.025101925"/>
        <position kp="99.0984277823" kv="6.30880185368" forcerange="-139 139"/>
      </default>
      <default class="m5020">
        <joint armature="0.003609725"/>
        <position kp="14.2506230987" kv="0.907222843318" forcerange="-25 25"/>
      </default>
      <default class="m5020x2">
        <joint armature="0.00721945"/>
        <position kp="28.5012461974" kv="1.81444568664" forcerange="-50 50"/>
      </default>
      <default class="m4010">
        <joint armature="0.00425"/>
        <position kp="16.7783274819" kv="1.06814150222" forcerange="-5 5"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="g1_grey" rgba="0.7 0.7 0.7 1"/>
    <material name="g1_dark" rgba="0.2 0.2 0.2 1"/>
  </asset>

  <worldbody>
    <!-- ============================== pelvis (floating base) ============================== -->
    <body name="pelvis" pos="0 0 0.76" childclass="g1">
      <freejoint name="floating_base_joint"/>
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813"
        diaginertia="0.010549 0.0093089 0.0079184"/>
      <geom class="vis" type="box" size="0.05 0.09 0.05" pos="0 0 -0.07" material="g1_dark"/>
      <geom class="col" size="0.065" fromto="0 -0.045 -0.08 0 0.045 -0.08"/>
      <site name="imu_pelvis" pos="0.04525 0 -0.08339"/>

      <!-- ------------------------------- left leg ------------------------------- -->
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122"
          mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="left_hip_pitch_joint" class="m7520_14" axis="0 1 0" range="-2.5307 2.8798"/>
        <geom class="vis" type="cylinder" size="0.045 0.025" pos="0 0.045 -0.02"
          quat="0.707107 0.707107 0 0" material="g1_dark"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934"
            quat="0.977808 -1.97119e-05 0.205576 -0.0403793" mass="1.52"
            diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="left_hip_roll_joint" class="m7520_22" axis="1 0 0" range="-0.5236 2.9671"/>
          <geom class="vis" type="capsule" size="0.05" fromto="0.025 0 -0.01 0.025 0 -0.09"/>
          <geom class="col" size="0.05" fromto="0.025 0 -0.01 0.025 0 -0.09"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181"
              mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="left_hip_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom class="vis" type="capsule" size="0.05" fromto="-0.005 0 -0.03 -0.065 0 -0.165"/>
            <geom class="col" size="0.05" fromto="-0.005 0 -0.03 -0.065 0 -0.165"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734"
              quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074"
                quat="0.923418 -0.0327699 0.0158246 0.382067" mass="1.932"
                diaginertia="0.0113804 0.0112778 0.00146458"/>
              <joint name="left_knee_joint" class="m7520_22" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom class="vis" type="capsule" size="0.04" fromto="0.008 0 -0.02 0.008 0 -0.25"/>
              <geom class="col" size="0.04" fromto="0.008 0 -0.02 0.008 0 -0.25"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053"
                  mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="left_ankle_pitch_joint" class="m5020x2" axis="0 1 0"
                  range="-0.87267 0.5236"/>
                <geom class="vis" type="sphere" size="0.02" material="g1_dark"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425"
                    quat="-0.000481092 0.728482 -0.000618967 0.685065" mass="0.608"
                    diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="left_ankle_roll_joint" class="m5020x2" axis="1 0 0"
                    range="-0.2618 0.2618"/>
                  <geom class="vis" type="box" size="0.09 0.035 0.012" pos="0.035 0 -0.022"
                    material="g1_dark"/>
                  <!-- Sole: two side rails and a heel and a toe bar (a rounded rectangle,
                       heel x = -0.05, toe x = 0.12, as the official contact points; no two
                       capsules share an end point); lowest point 0.035 m below the frame. -->
                  <geom name="left_sole_outer" class="sole" fromto="-0.035 0.03 -0.025 0.105 0.032 -0.025"/>
                  <geom name="left_sole_inner" class="sole" fromto="-0.035 -0.03 -0.025 0.105 -0.032 -0.025"/>
                  <geom name="left_sole_heel" class="sole" fromto="-0.05 -0.02 -0.025 -0.05 0.02 -0.025"/>
                  <geom name="left_sole_toe" class="sole" fromto="0.12 -0.025 -0.025 0.12 0.025 -0.025"/>
                  <site name="left_foot" pos="0.035 0 -0.035"/>
                  <site name="left_foot_touch" type="box" size="0.1 0.045 0.02" pos="0.035 0 -0.03"
                    rgba="1 0.5 0 0.2"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ------------------------------- right leg ------------------------------ -->
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122"
          mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <joint name="right_hip_pitch_joint" class="m7520_14" axis="0 1 0" range="-2.5307 2.8798"/>
        <geom class="vis" type="cylinder" size="0.045 0.025" pos="0 -0.045 -0.02"
          quat="0.707107 0.707107 0 0" material="g1_dark"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793"
            mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <joint name="right_hip_roll_joint" class="m7520_22" axis="1 0 0" range="-2.9671 0.5236"/>
          <geom class="vis" type="capsule" size="0.05" fromto="0.025 0 -0.01 0.025 0 -0.09"/>
          <geom class="col" size="0.05" fromto="0.025 0 -0.01 0.025 0 -0.09"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598"
              mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <joint name="right_hip_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.7576 2.7576"/>
            <geom class="vis" type="capsule" size="0.05" fromto="-0.005 0 -0.03 -0.065 0 -0.165"/>
            <geom class="col" size="0.05" fromto="-0.005 0 -0.03 -0.065 0 -0.165"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734"
              quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 -0.003964 -0.12074"
                quat="0.923439 0.0345276 0.0116333 -0.382012" mass="1.932"
                diaginertia="0.011374 0.0112843 0.00146452"/>
              <joint name="right_knee_joint" class="m7520_22" axis="0 1 0" range="-0.087267 2.8798"/>
              <geom class="vis" type="capsule" size="0.04" fromto="0.008 0 -0.02 0.008 0 -0.25"/>
              <geom class="col" size="0.04" fromto="0.008 0 -0.02 0.008 0 -0.25"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053"
                  mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <joint name="right_ankle_pitch_joint" class="m5020x2" axis="0 1 0"
                  range="-0.87267 0.5236"/>
                <geom class="vis" type="sphere" size="0.02" material="g1_dark"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425"
                    quat="0.000481092 0.728482 0.000618967 0.685065" mass="0.608"
                    diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <joint name="right_ankle_roll_joint" class="m5020x2" axis="1 0 0"
                    range="-0.2618 0.2618"/>
                  <geom class="vis" type="box" size="0.09 0.035 0.012" pos="0.035 0 -0.022"
                    material="g1_dark"/>
                  <geom name="right_sole_outer" class="sole" fromto="-0.035 -0.03 -0.025 0.105 -0.032 -0.025"/>
                  <geom name="right_sole_inner" class="sole" fromto="-0.035 0.03 -0.025 0.105 0.032 -0.025"/>
                  <geom name="right_sole_heel" class="sole" fromto="-0.05 -0.02 -0.025 -0.05 0.02 -0.025"/>
                  <geom name="right_sole_toe" class="sole" fromto="0.12 -0.025 -0.025 0.12 0.025 -0.025"/>
                  <site name="right_foot" pos="0.035 0 -0.035"/>
                  <site name="right_foot_touch" type="box" size="0.1 0.045 0.02" pos="0.035 0 -0.03"
                    rgba="1 0.5 0 0.2"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ------------------------------- waist + torso ------------------------------- -->
      <body name="waist_yaw_link">
        <inertial pos="0.003494 0.000233 0.018034" quat="0.289697 0.591001 -0.337795 0.672821"
          mass="0.214" diaginertia="0.000163531 0.000107714 0.000102205"/>
        <joint name="waist_yaw_joint" class="m7520_14" axis="0 0 1" range="-2.618 2.618"/>
        <geom class="vis" type="cylinder" size="0.04 0.015" pos="0 0 0.02"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.044">
          <inertial pos="0 2.3e-05 0" quat="0.5 0.5 -0.5 0.5" mass="0.086"
            diaginertia="8.245e-06 7.079e-06 6.339e-06"/>
          <joint name="waist_roll_joint" class="m5020x2" axis="1 0 0" range="-0.52 0.52"/>
          <body name="torso_link">
            <inertial pos="0.00203158 0.000339683 0.184568"
              quat="0.999803 -6.03319e-05 0.0198256 0.00131986" mass="7.818"
              diaginertia="0.121847 0.109825 0.0273735"/>
            <joint name="waist_pitch_joint" class="m5020x2" axis="0 1 0" range="-0.52 0.52"/>
            <geom class="vis" type="box" size="0.07 0.1 0.13" pos="0 0 0.16"/>
            <geom class="vis" type="sphere" size="0.065" pos="0.005 0 0.43" material="g1_dark"/>
            <geom class="col" size="0.09" fromto="0.005 0 0.07 0.005 0 0.23"/>
            <geom class="col" type="sphere" size="0.065" pos="0.005 0 0.43"/>
            <site name="imu_torso" pos="-0.03959 -0.00224 0.14792"/>

            <!-- ------------------------------- left arm ------------------------------- -->
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.24778"
              quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225"
                mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" class="m5020" axis="0 1 0"
                range="-3.0892 2.6704"/>
              <geom class="vis" type="cylinder" size="0.035 0.025" pos="0 0.035 -0.01"
                quat="0.707107 0.707107 0 0"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243"
                  quat="0.701256 -0.0196223 -0.00710317 0.712604" mass="0.643"
                  diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" class="m5020" axis="1 0 0"
                  range="-1.5882 2.2515"/>
                <geom class="vis" type="capsule" size="0.032" fromto="0 0.005 -0.02 0 0.005 -0.08"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009"
                    quat="0.716879 -0.0964829 -0.0679942 0.687134" mass="0.734"
                    diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" class="m5020" axis="0 0 1"
                    range="-2.618 2.618"/>
                  <geom class="vis" type="capsule" size="0.032" fromto="0.005 0 0.02 0.01 0 -0.075"/>
                  <geom class="col" size="0.032" fromto="0.005 0 0.02 0.01 0 -0.075"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062"
                      quat="0.541765 0.636132 0.388821 0.388129" mass="0.6"
                      diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" class="m5020" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom class="vis" type="capsule" size="0.03" fromto="0 0 -0.008 0.09 0 -0.01"/>
                    <geom class="col" size="0.03" fromto="0 0 -0.008 0.09 0 -0.01"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07"
                        quat="0.575338 0.411667 -0.574906 0.411094" mass="0.085445"
                        diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" class="m5020" axis="1 0 0"
                        range="-1.97222 1.97222"/>
                      <geom class="vis" type="cylinder" size="0.025 0.015" pos="0.02 0 0"
                        quat="0.707107 0 0.707107 0"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658"
                          quat="0.249998 0.661363 0.293036 0.643608" mass="0.48405"
                          diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" class="m4010" axis="0 1 0"
                          range="-1.61443 1.61443"/>
                        <geom class="vis" type="sphere" size="0.028" pos="0.023 0 0"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742"
                            quat="0.510571 0.526295 0.468078 0.493188" mass="0.254576"
                            diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" class="m4010" axis="0 0 1"
                            range="-1.61443 1.61443"/>
                          <!-- rubber hand -->
                          <geom class="vis" type="capsule" size="0.03" fromto="0.03 0 0 0.13 0.004 0"
                            material="g1_dark"/>
                          <geom class="col" size="0.03" fromto="0.05 0 0 0.13 0.004 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <!-- ------------------------------- right arm ------------------------------ -->
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.24778"
              quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152"
                mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" class="m5020" axis="0 1 0"
                range="-3.0892 2.6704"/>
              <geom class="vis" type="cylinder" size="0.035 0.025" pos="0 -0.035 -0.01"
                quat="0.707107 0.707107 0 0"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243"
                  quat="0.712604 -0.00710317 -0.0196223 0.701256" mass="0.643"
                  diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" class="m5020" axis="1 0 0"
                  range="-2.2515 1.5882"/>
                <geom class="vis" type="capsule" size="0.032" fromto="0 -0.005 -0.02 0 -0.005 -0.08"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009"
                    quat="0.687134 -0.0679942 -0.0964829 0.716879" mass="0.734"
                    diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" class="m5020" axis="0 0 1"
                    range="-2.618 2.618"/>
                  <geom class="vis" type="capsule" size="0.032" fromto="0.005 0 0.02 0.01 0 -0.075"/>
                  <geom class="col" size="0.032" fromto="0.005 0 0.02 0.01 0 -0.075"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062"
                      quat="0.388129 0.388821 0.636132 0.541765" mass="0.6"
                      diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" class="m5020" axis="0 1 0" range="-1.0472 2.0944"/>
                    <geom class="vis" type="capsule" size="0.03" fromto="0 0 -0.008 0.09 0 -0.01"/>
                    <geom class="col" size="0.03" fromto="0 0 -0.008 0.09 0 -0.01"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07"
                        quat="0.411667 0.575338 -0.411094 0.574906" mass="0.085445"
                        diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" class="m5020" axis="1 0 0"
                        range="-1.97222 1.97222"/>
                      <geom class="vis" type="cylinder" size="0.025 0.015" pos="0.02 0 0"
                        quat="0.707107 0 0.707107 0"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658"
                          quat="0.643608 0.293036 0.661363 0.249998" mass="0.48405"
                          diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" class="m4010" axis="0 1 0"
                          range="-1.61443 1.61443"/>
                        <geom class="vis" type="sphere" size="0.028" pos="0.023 0 0"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742"
                            quat="0.493188 0.468078 0.526295 0.510571" mass="0.254576"
                            diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" class="m4010" axis="0 0 1"
                            range="-1.61443 1.61443"/>
                          <geom class="vis" type="capsule" size="0.03" fromto="0.03 0 0 0.13 -0.004 0"
                            material="g1_dark"/>
                          <geom class="col" size="0.03" fromto="0.05 0 0 0.13 -0.004 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- pgmt.robot.DEFAULT_JOINT_POS at pgmt.robot.DEFAULT_ROOT_HEIGHT (tests keep them equal). -->
  <keyframe>
    <key name="stand" qpos="0 0 0.757 1 0 0 0
      -0.312 0 0 0.669 -0.363 0  -0.312 0 0 0.669 -0.363 0  0 0 0
      0.2 0.2 0 0.6 0 0 0  0.2 -0.2 0 0.6 0 0 0"
      ctrl="-0.312 0 0 0.669 -0.363 0  -0.312 0 0 0.669 -0.363 0  0 0 0
      0.2 0.2 0 0.6 0 0 0  0.2 -0.2 0 0.6 0 0 0"/>
  </keyframe>

  <!-- One position servo per joint, in pgmt.robot.JOINT_NAMES order. -->
  <actuator>
    <position name="left_hip_pitch" joint="left_hip_pitch_joint" class="m7520_14"/>
    <position name="left_hip_roll" joint="left_hip_roll_joint" class="m7520_22"/>
    <position name="left_hip_yaw" joint="left_hip_yaw_joint" class="m7520_14"/>
    <position name="left_knee" joint="left_knee_joint" class="m7520_22"/>
    <position name="left_ankle_pitch" joint="left_ankle_pitch_joint" class="m5020x2"/>
    <position name="left_ankle_roll" joint="left_ankle_roll_joint" class="m5020x2"/>
    <position name="right_hip_pitch" joint="right_hip_pitch_joint" class="m7520_14"/>
    <position name="right_hip_roll" joint="right_hip_roll_joint" class="m7520_22"/>
    <position name="right_hip_yaw" joint="right_hip_yaw_joint" class="m7520_14"/>
    <position name="right_knee" joint="right_knee_joint" class="m7520_22"/>
    <position name="right_ankle_pitch" joint="right_ankle_pitch_joint" class="m5020x2"/>
    <position name="right_ankle_roll" joint="right_ankle_roll_joint" class="m5020x2"/>
    <position name="waist_yaw" joint="waist_yaw_joint" class="m7520_14"/>
    <position name="waist_roll" joint="waist_roll_joint" class="m5020x2"/>
    <position name="waist_pitch" joint="waist_pitch_joint" class="m5020x2"/>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch_joint" class="m5020"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll_joint" class="m5020"/>
    <position name="left_shoulder_yaw" joint="left_shoulder_yaw_joint" class="m5020"/>
    <position name="left_elbow" joint="left_elbow_joint" class="m5020"/>
    <position name="left_wrist_roll" joint="left_wrist_roll_joint" class="m5020"/>
    <position name="left_wrist_pitch" joint="left_wrist_pitch_joint" class="m4010"/>
    <position name="left_wrist_yaw" joint="left_wrist_yaw_joint" class="m4010"/>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch_joint" class="m5020"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll_joint" class="m5020"/>
    <position name="right_shoulder_yaw" joint="right_shoulder_yaw_joint" class="m5020"/>
    <position name="right_elbow" joint="right_elbow_joint" class="m5020"/>
    <position name="right_wrist_roll" joint="right_wrist_roll_joint" class="m5020"/>
    <position name="right_wrist_pitch" joint="right_wrist_pitch_joint" class="m4010"/>
    <position name="right_wrist_yaw" joint="right_wrist_yaw_joint" class="m4010"/>
  </actuator>

  <!-- Names listed in pgmt.robot.SENSOR_NAMES. -->
  <sensor>
    <gyro name="imu_pelvis_gyro" site="imu_pelvis"/>
    <velocimeter name="imu_pelvis_linvel" site="imu_pelvis"/>
    <accelerometer name="imu_pelvis_acc" site="imu_pelvis"/>
    <framequat name="imu_pelvis_quat" objtype="site" objname="imu_pelvis"/>
    <gyro name="imu_torso_gyro" site="imu_torso"/>
    <velocimeter name="imu_torso_linvel" site="imu_torso"/>
    <accelerometer name="imu_torso_acc" site="imu_torso"/>
    <framequat name="imu_torso_quat" objtype="site" objname="imu_torso"/>
    <touch name="left_foot_touch" site="left_foot_touch"/>
    <touch name="right_foot_touch" site="right_foot_touch"/>
    <!-- [number of contacts, net contact force (3, world axes)]; the force is the one the foot
         exerts on what it touches, i.e. minus the ground reaction on the foot. -->
    <contact name="left_foot_contact" body1="left_ankle_roll_link" num="1" data="found force"
      reduce="netforce"/>
    <contact name="right_foot_contact" body1="right_ankle_roll_link" num="1" data="found force"
      reduce="netforce"/>
  </sensor>
</mujoco>
