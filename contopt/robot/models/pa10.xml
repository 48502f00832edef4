<!--
  Mitsubishi PA-10 (7 DOF), as used in Mansard & Khatib, ICRA 2008, sections V-VI:
  a 7-joint arm S1 S2 S3 E1 E2 W1 W2 with a camera at the end effector.

  Read by both engines: pinocchio.buildModelFromMJCF(path) and
  mujoco.MjModel.from_xml_path(str(path)) (see contopt.robot.RobotModel, which checks
  at load time that both give the same joints, order, limits and gravity).

  WHAT COMES FROM WHERE (see /work/shared/ROBOT_DATA.md for the collected data)
  * Kinematics: modified (Craig) Denavit-Hartenberg of the HuMAnS / siconos PA10-7CE
    model, twists alpha_{i-1} = 0, -pi/2, pi/2, -pi/2, pi/2, -pi/2, pi/2, all a = 0,
    with the PA-10-7C link lengths (libmove3d pa10Const.h, HuMAnS arm links):
    base->S2 d1 = 0.317, S2->E1 d3 = 0.450, E1->W1 d5 = 0.480, W1->flange 0.070 m.
    Each body frame below IS the modified-DH frame i (body pos = Rx(alpha_{i-1})(0,0,d_i),
    quat = Rx(alpha_{i-1}), hinge about the body's z axis through its origin), so
    q = 0 is the arm stretched straight up (a singular configuration), as in the DH model.
  * Joint ranges (deg, symmetric): the "often quoted" set 177, 94, 174, 137, 255, 165, 255.
    The sources disagree: ARTE / a public URDF give S2 91 and W2 360 or 165, the siconos
    Scilab model 97 and 270. S2 = 94 and W2 = 255 are unconfirmed (ASSUMPTION).
  * Masses, centres of mass and inertias: HuMAnS PA10-7CE, expressed in the
    modified-DH frames. ASSUMED: the inertias are about the centre of mass with principal
    axes along the link frame (the source gives only Ixx = Iyy and Izz).
    Link 4: the source repeats link 3's inertia (a copy error, link 4 has 2.04 kg, link 3
    5.64 kg). HANDLED by keeping link 3's radii of gyration and scaling by the mass ratio:
    I4 = (2.04 / 5.64) I3 = (0.00293847, 0.00293847, 0.00207043) kg m^2 (ASSUMPTION).
    Link 7: ASSUMED the HuMAnS frame 7 is at the wrist centre (d7 = 0) and the flange is
    a tool offset of 0.070 m along z7, so the centre of mass (0, 0, 0.022) lies between
    the wrist centre and the flange.
  * Rotor inertias (reflected through the gears, added to the mass-matrix diagonal):
    0.75, 0.75, 0.2125, 0.2125, 0.00575, 0.00575, 0.00575 kg m^2, as MuJoCo `armature`
    (pinocchio reads it too: crba includes it, like mj_fullM).
  * No joint damping or friction (HuMAnS has a friction model, not reproduced here); a
    simulation that wants viscous friction sets m.dof_damping itself. MuJoCo's damping is
    not part of qfrc_bias, and pinocchio's rnea / aba never include it.
  * Collision shapes: simple capsules sized by eye around the link axes (ASSUMPTION; no
    public CAD was used). They are also the visual shapes (rgba only).

  ACTUATORS AND CONTROL
  * One `motor` per joint (gear 1, torque in N m), ctrl unlimited (ctrllimited="false"):
    the torque-level controllers write d.ctrl directly. The PA-10 torque limits
    158, 158, 68, 68, 17, 17, 17 N m (siconos) are NOT enforced by the model.
  * Velocity control is done by the simulation code (contopt's simulator), which turns a
    desired joint velocity into a torque or integrates it kinematically; there is no
    velocity servo in this file.

  FRAMES
  * site "ee": the tool flange, 0.070 m along z7 from the wrist centre, axes of frame 7.
  * site "camera": optical centre 0.05 m beyond the flange, with the PINHOLE convention
    used by the vision code: +z forward (optical axis, along z7), +x right, +y down
    (image rows). The MuJoCo <camera name="camera"> is at the same position but, as every
    MuJoCo camera, looks along its own -z with +y up: its orientation is the site's
    rotated by pi about x (quat 0 1 0 0 relative to the site). Use the SITE for control
    and interaction matrices, the camera only for rendering.

  CONTACTS
  * Robot geoms: contype 1, conaffinity 0, so links never collide with each other.
    Floor: contype 0, conaffinity 1 (robot links touch it). A scenario obstacle that must
    touch the robot needs conaffinity 1; one that must only be seen uses conaffinity 0.

  PINOCCHIO TRAP: pin 4.1.0's MJCF loader ignores pos/quat of the top-level body under
  <worldbody>, hence the identity body "mount"; move the robot with "base"'s pos/quat.
-->
<mujoco model="pa10">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>

  <visual>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.7"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
  </asset>

  <default>
    <joint type="hinge" axis="0 0 1" damping="0"/>
    <geom type="capsule" contype="1" conaffinity="0" rgba="0.9 0.9 0.92 1"/>
    <site size="0.01" rgba="1 0 0 1"/>
  </default>

  <worldbody>
    <light name="key" pos="1.5 -1.5 3" dir="-0.5 0.5 -1" directional="true"/>
    <light name="fill" pos="-1.5 1.5 3" dir="0.5 -0.5 -1" directional="true" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="grid" contype="0" conaffinity="1"/>

    <body name="mount">
      <body name="base" pos="0 0 0">
        <geom name="base" type="cylinder" size="0.09 0.06" pos="0 0 0.06" rgba="0.3 0.3 0.35 1"/>

        <body name="link1" pos="0 0 0.317">
          <joint name="S1" armature="0.75" range="-177 177"/>
          <inertial pos="0 0 -0.01" mass="9.22" diaginertia="0.122706 0.122706 0.0530564"/>
          <geom name="link1" fromto="0 0 -0.197 0 0 0" size="0.08"/>

          <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
            <joint name="S2" armature="0.75" range="-94 94"/>
            <inertial pos="0 -0.2 0" mass="4.51" diaginertia="0.055035 0.055035 0.018144"/>
            <geom name="link2" fromto="0 0 0 0 -0.30 0" size="0.07"/>

            <body name="link3" pos="0 -0.45 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <joint name="S3" armature="0.2125" range="-174 174"/>
              <inertial pos="0 0 -0.035" mass="5.64" diaginertia="0.008124 0.008124 0.00572413"/>
              <geom name="link3" fromto="0 0 -0.15 0 0 0" size="0.065"/>

              <body name="link4" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <joint name="E1" armature="0.2125" range="-137 137"/>
                <inertial pos="0 -0.115 0" mass="2.04" diaginertia="0.00293847 0.00293847 0.00207043"/>
                <geom name="link4" fromto="0 0 0 0 -0.30 0" size="0.06"/>

                <body name="link5" pos="0 -0.48 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <joint name="E2" armature="0.00575" range="-255 255"/>
                  <inertial pos="0 0 -0.084" mass="2.61" diaginertia="0.002546007 0.002546007 0.002747347"/>
                  <geom name="link5" fromto="0 0 -0.18 0 0 0" size="0.055"/>

                  <body name="link6" quat="0.7071067811865476 -0.7071067811865476 0 0">
                    <joint name="W1" armature="0.00575" range="-165 165"/>
                    <inertial pos="0 -0.042 0" mass="2.07" diaginertia="0.002977 0.002977 0.001141"/>
                    <geom name="link6" fromto="0 0 0 0 -0.04 0" size="0.05"/>

                    <body name="link7" quat="0.7071067811865476 0.7071067811865476 0 0">
                      <joint name="W2" armature="0.00575" range="-255 255"/>
                      <inertial pos="0 0 0.022" mass="1.05" diaginertia="0.0005294 0.0005294 0.0004"/>
                      <geom name="link7" fromto="0 0 0.03 0 0 0.07" size="0.04"/>
                      <geom name="camera_body" fromto="0 0 0.075 0 0 0.11" size="0.03" rgba="0.2 0.2 0.2 1"/>
                      <site name="ee" pos="0 0 0.07"/>
                      <site name="camera" pos="0 0 0.12" rgba="0 0 1 1"/>
                      <camera name="camera" pos="0 0 0.12" quat="0 1 0 0" fovy="60"/>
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

  <actuator>
    <motor name="S1" joint="S1" gear="1" ctrllimited="false"/>
    <motor name="S2" joint="S2" gear="1" ctrllimited="false"/>
    <motor name="S3" joint="S3" gear="1" ctrllimited="false"/>
    <motor name="E1" joint="E1" gear="1" ctrllimited="false"/>
    <motor name="E2" joint="E2" gear="1" ctrllimited="false"/>
    <motor name="W1" joint="W1" gear="1" ctrllimited="false"/>
    <motor name="W2" joint="W2" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
