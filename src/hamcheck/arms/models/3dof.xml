<!-- hamcheck 3dof: one capsule carried by three hinges about x, then y, then z, all at the
     same point (the paper's 3-DoF arm). Dissipation-free, contacts off. Gravity does work
     here, so V(q) matters. The mass matrix is singular at |q2| = pi/2 (gimbal lock). -->
<mujoco model="3dof">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="0.0002" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" damping="0" frictionloss="0" armature="0" stiffness="0" limited="false"/>
    <geom type="capsule" size="0.05" density="4000" contype="0" conaffinity="0"/>
    <motor gear="1" ctrllimited="false"/>
  </default>
  <worldbody>
    <body name="link" pos="0 0 0">
      <joint name="joint_x" axis="1 0 0" pos="0 0 0"/>
      <joint name="joint_y" axis="0 1 0" pos="0 0 0"/>
      <joint name="joint_z" axis="0 0 1" pos="0 0 0"/>
      <geom name="link" fromto="0 0 0 0.5 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor_x" joint="joint_x"/>
    <motor name="motor_y" joint="joint_y"/>
    <motor name="motor_z" joint="joint_z"/>
  </actuator>
</mujoco>
