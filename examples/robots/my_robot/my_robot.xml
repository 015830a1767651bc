<!-- A small hand-written humanoid whose names do not follow the shared
     conventions: its profile.toml maps them. About 3 kg, head camera 0.535 m
     above the soles when standing with all joints at 0. -->
<mujoco model="my_robot">
  <compiler angle="radian"/>

  <default>
    <default class="servo">
      <joint damping="0.8" armature="0.015" frictionloss="0.05" limited="true"/>
      <position kp="15" forcerange="-6 6" ctrllimited="true"/>
    </default>
    <geom rgba="0.55 0.6 0.7 1"/>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.375">
      <freejoint name="floating_base"/>
      <geom name="chassis_box" type="box" size="0.05 0.07 0.08" mass="1.2"/>
      <site name="imu" pos="0 0 0"/>
      <site name="imu_trunk" pos="-0.03 0 -0.04"/>
      <body name="skull" pos="0 0 0.12">
        <geom name="skull_ball" type="sphere" size="0.05" pos="0 0 0.01" mass="0.3"/>
        <site name="head_cam" pos="0.04 0 0.04"/>
      </body>

      <body name="l_upper_arm" pos="0 0.1 0.06">
        <joint name="l_shoulder_pitch_j" class="servo" axis="0 1 0" range="-3.14 3.14"/>
        <joint name="l_arm_roll_j" class="servo" axis="1 0 0" range="-0.2 1.6"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.02" mass="0.1"/>
        <body name="l_forearm" pos="0 0 -0.11">
          <joint name="l_elbow_j" class="servo" axis="0 1 0" range="-2.5 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.018" mass="0.08"/>
        </body>
      </body>
      <body name="r_upper_arm" pos="0 -0.1 0.06">
        <joint name="r_shoulder_pitch_j" class="servo" axis="0 1 0" range="-3.14 3.14"/>
        <joint name="r_arm_roll_j" class="servo" axis="1 0 0" range="-1.6 0.2"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.02" mass="0.1"/>
        <body name="r_forearm" pos="0 0 -0.11">
          <joint name="r_elbow_j" class="servo" axis="0 1 0" range="-2.5 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.018" mass="0.08"/>
        </body>
      </body>

      <body name="l_thigh" pos="0 0.04 -0.09">
        <joint name="l_hip_roll_j" class="servo" axis="1 0 0" range="-0.5 0.5"/>
        <joint name="l_hip_pitch_j" class="servo" axis="0 1 0" range="-2.2 0.8"/>
        <geom type="capsule" fromto="0 0 -0.01 0 0 -0.12" size="0.025" mass="0.25"/>
        <body name="l_shank" pos="0 0 -0.13">
          <joint name="l_knee_j" class="servo" axis="0 1 0" range="0 2.5"/>
          <geom type="capsule" fromto="0 0 -0.01 0 0 -0.11" size="0.022" mass="0.2"/>
          <body name="l_foot_link" pos="0 0 -0.13">
            <joint name="l_ankle_j" class="servo" axis="0 1 0" range="-1.2 1.2"/>
            <geom name="l_sole_box" type="box" size="0.06 0.035 0.01" pos="0.015 0 -0.015" mass="0.12"/>
            <site name="l_sole" pos="0.015 0 -0.025"/>
          </body>
        </body>
      </body>
      <body name="r_thigh" pos="0 -0.04 -0.09">
        <joint name="r_hip_roll_j" class="servo" axis="1 0 0" range="-0.5 0.5"/>
        <joint name="r_hip_pitch_j" class="servo" axis="0 1 0" range="-2.2 0.8"/>
        <geom type="capsule" fromto="0 0 -0.01 0 0 -0.12" size="0.025" mass="0.25"/>
        <body name="r_shank" pos="0 0 -0.13">
          <joint name="r_knee_j" class="servo" axis="0 1 0" range="0 2.5"/>
          <geom type="capsule" fromto="0 0 -0.01 0 0 -0.11" size="0.022" mass="0.2"/>
          <body name="r_foot_link" pos="0 0 -0.13">
            <joint name="r_ankle_j" class="servo" axis="0 1 0" range="-1.2 1.2"/>
            <geom name="r_sole_box" type="box" size="0.06 0.035 0.01" pos="0.015 0 -0.015" mass="0.12"/>
            <site name="r_sole" pos="0.015 0 -0.025"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="L_elbow_servo" class="servo" joint="l_elbow_j" ctrlrange="-2.5 0"/>
    <position name="L_shoulder_servo" class="servo" joint="l_shoulder_pitch_j" ctrlrange="-3.14 3.14"/>
    <position name="L_arm_roll_servo" class="servo" joint="l_arm_roll_j" ctrlrange="-0.2 1.6"/>
    <position name="L_hip_roll_servo" class="servo" joint="l_hip_roll_j" ctrlrange="-0.5 0.5"/>
    <position name="L_hip_servo" class="servo" joint="l_hip_pitch_j" ctrlrange="-2.2 0.8"/>
    <position name="L_knee_servo" class="servo" joint="l_knee_j" ctrlrange="0 2.5"/>
    <position name="L_ankle_servo" class="servo" joint="l_ankle_j" ctrlrange="-1.2 1.2"/>
    <position name="R_elbow_servo" class="servo" joint="r_elbow_j" ctrlrange="-2.5 0"/>
    <position name="R_shoulder_servo" class="servo" joint="r_shoulder_pitch_j" ctrlrange="-3.14 3.14"/>
    <position name="R_arm_roll_servo" class="servo" joint="r_arm_roll_j" ctrlrange="-1.6 0.2"/>
    <position name="R_hip_roll_servo" class="servo" joint="r_hip_roll_j" ctrlrange="-0.5 0.5"/>
    <position name="R_hip_servo" class="servo" joint="r_hip_pitch_j" ctrlrange="-2.2 0.8"/>
    <position name="R_knee_servo" class="servo" joint="r_knee_j" ctrlrange="0 2.5"/>
    <position name="R_ankle_servo" class="servo" joint="r_ankle_j" ctrlrange="-1.2 1.2"/>
  </actuator>

  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
  </sensor>
</mujoco>
