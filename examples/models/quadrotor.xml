<!-- A four-rotor quadrotor: thrust sites on the free base, all along the body z axis, one-sided
     thrust 0..8 N each with a rotor drag torque of alternating sign. `codesign isotropy` gives
     eta = 0: it cannot push its centre of mass sideways or down. -->
<mujoco model="quadrotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.05"/>
    <body name="frame" pos="0 0 0.3">
      <freejoint name="root"/>
      <geom name="hub" type="box" size="0.06 0.06 0.025" mass="0.9"/>
      <geom name="arm_a" type="capsule" fromto="-0.15 -0.15 0 0.15 0.15 0" size="0.01" mass="0.1"/>
      <geom name="arm_b" type="capsule" fromto="-0.15 0.15 0 0.15 -0.15 0" size="0.01" mass="0.1"/>
      <site name="rotor0" pos="0.15 0.15 0.02" zaxis="0 0 1"/>
      <site name="rotor1" pos="-0.15 0.15 0.02" zaxis="0 0 1"/>
      <site name="rotor2" pos="-0.15 -0.15 0.02" zaxis="0 0 1"/>
      <site name="rotor3" pos="0.15 -0.15 0.02" zaxis="0 0 1"/>
    </body>
  </worldbody>
  <actuator>
    <general name="rotor0" site="rotor0" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <general name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <general name="rotor2" site="rotor2" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <general name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
  </actuator>
  <keyframe>
    <key name="hover" qpos="0 0 0.3 1 0 0 0"/>
  </keyframe>
</mujoco>
