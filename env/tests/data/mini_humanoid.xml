<!-- A minimal humanoid that follows RoboCraft's robot conventions, written
     for the env's tests: floating base `torso_2023` with free joint `root`,
     sites trunk/torso/camera/left_foot/right_foot, a gyro, and position
     servos named after their joints. Primitive geoms only, so tests are fast. -->
<mujoco model="mini_humanoid">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <joint damping="0.5" armature="0.01" frictionloss="0.05"/>
    <position kp="12" forcerange="-6 6"/>
    <geom density="600"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="torso_2023" pos="0 0 0.46">
      <freejoint name="root"/>
      <site name="torso" pos="0 0 0.05"/>
      <site name="trunk" pos="0 0 0.1"/>
      <site name="camera" pos="0.03 0 0.29"/>
      <geom name="torso" type="box" size="0.05 0.08 0.1" pos="0 0 0.1"/>
      <geom name="head" type="sphere" size="0.05" pos="0 0 0.26"/>
      <body name="left_shoulder" pos="0 0.1 0.17">
        <joint name="left_shoulder_pitch" axis="0 1 0" range="-3 3"/>
        <geom type="sphere" size="0.025"/>
        <body name="left_upper_arm">
          <joint name="left_shoulder_roll" axis="1 0 0" range="-0.3 1.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.12" size="0.02"/>
          <body name="left_forearm" pos="0 0 -0.12">
            <joint name="left_elbow" axis="0 1 0" range="-2.5 0.3"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.018"/>
          </body>
        </body>
      </body>
      <body name="right_shoulder" pos="0 -0.1 0.17">
        <joint name="right_shoulder_pitch" axis="0 1 0" range="-3 3"/>
        <geom type="sphere" size="0.025"/>
        <body name="right_upper_arm">
          <joint name="right_shoulder_roll" axis="1 0 0" range="-1.5 0.3"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.12" size="0.02"/>
          <body name="right_forearm" pos="0 0 -0.12">
            <joint name="right_elbow" axis="0 1 0" range="-2.5 0.3"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.018"/>
          </body>
        </body>
      </body>
      <body name="left_thigh" pos="0 0.05 0">
        <joint name="left_hip_pitch" axis="0 1 0" range="-2.5 1.0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/>
        <body name="left_shank" pos="0 0 -0.2">
          <joint name="left_knee" axis="0 1 0" range="0 2.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.025"/>
          <body name="left_foot_link" pos="0 0 -0.2">
            <joint name="left_ankle_pitch" axis="0 1 0" range="-1.2 1.2"/>
            <geom type="box" size="0.06 0.03 0.01" pos="0.02 0 -0.03"/>
            <site name="left_foot" pos="0.02 0 -0.04"/>
          </body>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.05 0">
        <joint name="right_hip_pitch" axis="0 1 0" range="-2.5 1.0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/>
        <body name="right_shank" pos="0 0 -0.2">
          <joint name="right_knee" axis="0 1 0" range="0 2.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.025"/>
          <body name="right_foot_link" pos="0 0 -0.2">
            <joint name="right_ankle_pitch" axis="0 1 0" range="-1.2 1.2"/>
            <geom type="box" size="0.06 0.03 0.01" pos="0.02 0 -0.03"/>
            <site name="right_foot" pos="0.02 0 -0.04"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch" ctrlrange="-3 3"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll" ctrlrange="-0.3 1.5"/>
    <position name="left_elbow" joint="left_elbow" ctrlrange="-2.5 0.3"/>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch" ctrlrange="-3 3"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll" ctrlrange="-1.5 0.3"/>
    <position name="right_elbow" joint="right_elbow" ctrlrange="-2.5 0.3"/>
    <position name="left_hip_pitch" joint="left_hip_pitch" ctrlrange="-2.5 1.0"/>
    <position name="left_knee" joint="left_knee" ctrlrange="0 2.5"/>
    <position name="left_ankle_pitch" joint="left_ankle_pitch" ctrlrange="-1.2 1.2"/>
    <position name="right_hip_pitch" joint="right_hip_pitch" ctrlrange="-2.5 1.0"/>
    <position name="right_knee" joint="right_knee" ctrlrange="0 2.5"/>
    <position name="right_ankle_pitch" joint="right_ankle_pitch" ctrlrange="-1.2 1.2"/>
  </actuator>
  <sensor>
    <gyro name="gyro" site="torso"/>
  </sensor>
</mujoco>
