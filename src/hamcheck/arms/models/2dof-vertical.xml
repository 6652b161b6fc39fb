<!-- hamcheck 2dof-vertical: the 2dof arm turned to swing in a vertical plane (hinges about y),
     so gravity does work and V(q) matters: a double pendulum. Not in the paper; a third model
     that exercises the potential-energy terms. Dissipation-free, contacts off. -->
<mujoco model="2dof-vertical">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="0.0002" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" damping="0" frictionloss="0" armature="0" stiffness="0" limited="false"/>
    <geom type="capsule" size="0.05" density="4000" contype="0" conaffinity="0"/>
    <motor gear="1" ctrllimited="false"/>
  </default>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" axis="0 1 0" pos="0 0 0"/>
      <geom name="link1" fromto="0 0 0 0.5 0 0"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="joint2" axis="0 1 0" pos="0 0 0"/>
        <geom name="link2" fromto="0 0 0 0.5 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="joint1"/>
    <motor name="motor2" joint="joint2"/>
  </actuator>
</mujoco>
