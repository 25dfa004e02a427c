<!-- An eight-rotor cube-frame drone: one rotor at each corner of a 0.2 m cube frame, thrust 0..10 N
     pointing outward along the corner's diagonal, rotor drag torques of alternating sign. Its columns
     are the analytic rotor model's d_i / m (`codesign isotropy cube --kind rotor` gives the same eta). -->
<mujoco model="cube_octorotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.05"/>
    <body name="frame" pos="0 0 0.5">
      <freejoint name="root"/>
      <geom name="hub" type="box" size="0.05 0.05 0.05" mass="1.2"/>
      <geom name="cage" type="box" size="0.1 0.1 0.1" mass="0.8" contype="0" conaffinity="0" rgba="0.5 0.5 0.5 0.2"/>
      <site name="rotor0" pos="0.1000 0.1000 0.1000" zaxis="0.577350269 0.577350269 0.577350269"/>
      <site name="rotor1" pos="0.1000 0.1000 -0.1000" zaxis="0.577350269 0.577350269 -0.577350269"/>
      <site name="rotor2" pos="0.1000 -0.1000 0.1000" zaxis="0.577350269 -0.577350269 0.577350269"/>
      <site name="rotor3" pos="0.1000 -0.1000 -0.1000" zaxis="0.577350269 -0.577350269 -0.577350269"/>
      <site name="rotor4" pos="-0.1000 0.1000 0.1000" zaxis="-0.577350269 0.577350269 0.577350269"/>
      <site name="rotor5" pos="-0.1000 0.1000 -0.1000" zaxis="-0.577350269 0.577350269 -0.577350269"/>
      <site name="rotor6" pos="-0.1000 -0.1000 0.1000" zaxis="-0.577350269 -0.577350269 0.577350269"/>
      <site name="rotor7" pos="-0.1000 -0.1000 -0.1000" zaxis="-0.577350269 -0.577350269 -0.577350269"/>
    </body>
  </worldbody>
  <actuator>
    <general name="rotor0" site="rotor0" gear="0 0 1 0 0 0.016" ctrlrange="0 10"/>
    <general name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.016" ctrlrange="0 10"/>
    <general name="rotor2" site="rotor2" gear="0 0 1 0 0 0.016" ctrlrange="0 10"/>
    <general name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.016" ctrlrange="0 10"/>
    <general name="rotor4" site="rotor4" gear="0 0 1 0 0 0.016" ctrlrange="0 10"/>
    <general name="rotor5" site="rotor5" gear="0 0 1 0 0 -0.016" ctrlrange="0 10"/>
    <general name="rotor6" site="rotor6" gear="0 0 1 0 0 0.016" ctrlrange="0 10"/>
    <general name="rotor7" site="rotor7" gear="0 0 1 0 0 -0.016" ctrlrange="0 10"/>
  </actuator>
  <keyframe>
    <key name="hover" qpos="0 0 0.5 1 0 0 0"/>
  </keyframe>
</mujoco>
