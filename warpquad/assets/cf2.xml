<!-- Crazyflie 2.x-class quadcopter for warpquad.
     Mass and inertia as in MuJoCo Menagerie's bitcraze_crazyflie_2 (cf2.xml).
     The motors are not MuJoCo actuators: the CTBR controller kernel writes the
     total thrust and body torque into xfrc_applied (measured fastest, see sim.py).
     No contacts or constraints: the floor is a termination condition, not a geom
     that collides. eulerdamp is disabled because with njmax=0 mujoco-warp 4.0's
     implicit-damping path leaves qpos/qvel unchanged (pinned by a test). -->
<mujoco model="cf2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" constraint="disable" eulerdamp="disable"/>
  </option>
  <worldbody>
    <body name="cf2" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="2.3951e-5 2.3951e-5 3.2347e-5"/>
      <geom name="frame" type="box" size="0.03 0.03 0.008" contype="0" conaffinity="0" mass="0" rgba="0.2 0.2 0.2 1"/>
      <site name="m1" pos="0.0281 -0.0281 0.004" size="0.01"/>
      <site name="m2" pos="-0.0281 -0.0281 0.004" size="0.01"/>
      <site name="m3" pos="-0.0281 0.0281 0.004" size="0.01"/>
      <site name="m4" pos="0.0281 0.0281 0.004" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
