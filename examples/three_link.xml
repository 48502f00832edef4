<!--
  A small 3-joint arm to show how to use your own model with contopt.robot.RobotModel.
  Rules for a model both engines read alike (checked when it is loaded):
  * hinge or slide joints only (no free / ball joint: nq must equal nv), with ranges;
  * the top-level body under <worldbody> is an identity body ("mount"): Pinocchio's MJCF
    loader ignores pos/quat of a joint-less top-level body, so offsets go one level down;
  * one joint per body: Pinocchio merges several joints of one body into a composite
    joint that MuJoCo does not have (refused at load);
  * name the frames you want to control with a <site>.
-->
<mujoco model="three_link">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001"/>
  <default>
    <joint type="hinge" damping="0.1" armature="0.01"/>
    <geom type="capsule" size="0.04" contype="1" conaffinity="0" rgba="0.8 0.6 0.3 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" contype="0" conaffinity="1"/>
    <body name="mount">
      <body name="base" pos="0 0 0.1">
        <geom type="cylinder" size="0.08 0.05" rgba="0.3 0.3 0.3 1"/>
        <body name="turret" pos="0 0 0.05">
          <joint name="yaw" axis="0 0 1" range="-170 170"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
          <body name="upper">
            <joint name="shoulder" axis="0 1 0" range="-90 90"/>
            <inertial pos="0 0 0.2" mass="2.0" diaginertia="0.03 0.03 0.004"/>
            <geom fromto="0 0 0 0 0 0.4"/>
            <body name="fore" pos="0 0 0.4">
              <joint name="elbow" axis="0 1 0" range="-150 150"/>
              <inertial pos="0 0 0.15" mass="1.0" diaginertia="0.008 0.008 0.001"/>
              <geom fromto="0 0 0 0 0 0.3" size="0.03"/>
              <site name="tip" pos="0 0 0.3"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="yaw"/>
    <motor joint="shoulder"/>
    <motor joint="elbow"/>
  </actuator>
</mujoco>
