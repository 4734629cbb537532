<!-- Cart-pole in the shape of Gymnasium's InvertedPendulum (a pole on a cart on a rail,
     one force actuator on the cart), for validating PPO settings on this stack. -->
<mujoco model="cartpole">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" integrator="Euler">
    <flag contact="disable" constraint="disable" eulerdamp="disable"/>
  </option>
  <default>
    <joint damping="1"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <geom name="rail" type="capsule" fromto="-1 0 0 1 0 0" size="0.02"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0"/>
      <geom name="cart" type="capsule" fromto="0 0 0 0.001 0 0" size="0.1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0.001 0 0.6" size="0.049"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="push" joint="slider" gear="100" ctrlrange="-3 3" ctrllimited="true"/>
  </actuator>
</mujoco>
