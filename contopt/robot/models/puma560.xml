<!--
  Unimation PUMA 560 (6 DOF), the real robot of Mansard & Khatib, ICRA 2008,
  section VI-B, Fig. 8: joints J1 (waist) J2 (shoulder) J3 (elbow) J4 J5 J6 (wrist),
  with a camera at the end effector.

  Read by both engines: pinocchio.buildModelFromMJCF(path) and
  mujoco.MjModel.from_xml_path(str(path)) (contopt.robot.RobotModel checks at load time
  that both give the same joints, order, limits, armatures, gravity and placements).

  WHAT COMES FROM WHERE (see /work/shared/ROBOT_DATA.md for the collected data)
  * Kinematics, masses, centres of mass, inertias, motor inertias and gear ratios:
    Corke & Armstrong-Helouvry, "A search for consensus among model parameters reported
    for the PUMA 560 robot" (ICRA 1994), as in the Robotics Toolbox's mdl_puma560,
    STANDARD Denavit-Hartenberg:
       j   d        a        alpha
       1   0        0        +pi/2
       2   0        0.4318   0
       3   0.15005  0.0203   -pi/2
       4   0.4318   0        +pi/2
       5   0        0        -pi/2
       6   0        0        0
    Standard DH: frame i = frame i-1 * Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i). Each body
    "link<i>" below is frame i-1 turned by its hinge J<i> (about the body's z axis);
    its child sits at pos (a_i, 0, d_i) with quat Rx(alpha_i), so the child's frame
    (before its own joint) is DH frame i. q = 0 is Corke's "qz": upper arm and
    the upper arm horizontal along +x of the base and the forearm vertical (the wrist
    centre (0.4521, -0.15005, 0.4318) m from the shoulder, the ee site pointing up;
    gravity torques there 0, 37.48, 0.249, 0, 0, 0 N m, those of the Toolbox's
    gravload(qz)).
  * Link i's inertial data are given in DH frame i (centre of mass r_i, principal
    inertias about the centre of mass along frame i's axes): in body link<i> they sit at
    pos (a_i, 0, d_i) + Rx(alpha_i) r_i, with quat Rx(alpha_i).
       link 2: r = (-0.3638, 0.006, 0.2275) -> pos (0.0680, 0.006, 0.2275)
       link 3: r = (-0.0203, -0.0141, 0.070) -> pos (0, 0.070, 0.16415)
       link 4: r = (0, 0.019, 0) -> pos (0, 0, 0.4508)
       link 6: r = (0, 0, 0.032) -> pos (0, 0, 0.032)
    Link 3's inertias (0.066, 0.086, 0.0125) violate the triangle inequality
    (Ixx + Izz >= Iyy), which MuJoCo refuses: ASSUMED Izz = 0.020, the smallest change
    that makes them physical (0.066 + 0.020 = 0.086).
    Link 1 has no mass in the source, only Iyy = 0.35 kg m^2 about y1, which is the
    joint-1 axis. MuJoCo needs inertias that satisfy the triangle inequality: ASSUMED
    0.175 kg m^2 about x1 and z1, and a positive mass: ASSUMED 1e-6 kg at the origin of
    frame 1, on the joint-1 axis, which no other joint moves. Link 1 only ever turns about the joint-1 axis (fixed
    in the world, a principal axis), so these two values enter neither the mass matrix
    nor the bias forces.
  * Rotor inertias reflected through the gears, Jm G^2 (Jm = 200e-6 kg m^2 for joints
    1-3 and 33e-6 for 4-6; G = -62.61, 107.82, -53.71, 76.04, 71.92, 76.69):
    0.78400, 2.32503, 0.57695, 0.19081, 0.17069, 0.19408 kg m^2, as MuJoCo `armature`
    (pinocchio reads it too: crba includes it, like mj_fullM).
  * Joint ranges (deg, from the same table): J1 -160..160, J2 -45..225, J3 -225..45,
    J4 -110..170, J5 -100..100, J6 -266..266.
  * The base: the shoulder (DH frame 0) is ASSUMED 0.6718 m above the floor (the
    PUMA 560's shoulder height; the Toolbox puts frame 0 at the origin), on a fixed
    pedestal geom.
  * No joint friction (Corke's table has Coulomb and viscous friction, not reproduced:
    contopt's laws model none; a simulation that wants it sets m.dof_damping itself).
  * Collision shapes: capsules sized by eye around the links (ASSUMPTION; no CAD).

  ACTUATORS AND CONTROL
  * One `motor` per joint (gear 1, torque in N m at the joint), ctrl unlimited.

  FRAMES
  * site "ee": the tool flange, ASSUMED 0.05625 m along z6 from the wrist centre (the
    Toolbox's frame 6 is at the wrist centre, d6 = 0).
  * site "camera": the eye-in-hand camera, PINHOLE convention of the vision code (+z
    forward along z6, +x right, +y down). ASSUMED mounted beside the tool, as such
    cameras usually are: optical centre 0.08 m off the flange axis (along x6) and 0.06 m
    beyond the flange, looking along z6. The offset is what lets J6 move the image (a
    camera on the axis of J6 would only roll the image, which the 3 image-moment
    features of the paper's task do not see). The MuJoCo <camera> is the site turned by
    pi about x (MuJoCo cameras look along -z, +y up): use the SITE for control.

  CONTACTS: as the PA-10 (robot contype 1 conaffinity 0, floor contype 0 conaffinity 1).

  PINOCCHIO TRAP: pin 4.1.0's MJCF loader ignores pos/quat of the top-level body under
  <worldbody>, hence the identity body "mount"; move the robot with "base"'s pos/quat.
-->
<mujoco model="puma560">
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
      <body name="base" pos="0 0 0.6718">
        <geom name="pedestal" type="cylinder" size="0.1 0.3" pos="0 0 -0.3718" rgba="0.3 0.3 0.35 1"/>

        <body name="link1">
          <joint name="J1" armature="0.78400242" range="-160 160"/>
          <inertial pos="0 0 0" quat="0.7071067811865476 0.7071067811865476 0 0" mass="1e-6"
                    diaginertia="0.175 0.35 0.175"/>
          <geom name="link1" fromto="0 0 -0.07 0 0 0.05" size="0.09"/>

          <body name="link2" quat="0.7071067811865476 0.7071067811865476 0 0">
            <joint name="J2" armature="2.32503048" range="-45 225"/>
            <inertial pos="0.068 0.006 0.2275" mass="17.4" diaginertia="0.13 0.524 0.539"/>
            <geom name="link2" fromto="0 0 0.2 0.4318 0 0.2" size="0.07"/>

            <body name="link3" pos="0.4318 0 0">
              <joint name="J3" armature="0.57695282" range="-225 45"/>
              <inertial pos="0 0.070 0.16415" quat="0.7071067811865476 -0.7071067811865476 0 0"
                        mass="4.8" diaginertia="0.066 0.086 0.020"/>
              <!-- the forearm: from DH frame 3 along z3 (body +y) to the wrist centre -->
              <geom name="link3" fromto="0.0203 0.0 0.15005 0.0203 0.38 0.15005" size="0.055"/>

              <body name="link4" pos="0.0203 0 0.15005" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <joint name="J4" armature="0.1908086928" range="-110 170"/>
                <inertial pos="0 0 0.4508" quat="0.7071067811865476 0.7071067811865476 0 0"
                          mass="0.82" diaginertia="1.8e-3 1.3e-3 1.8e-3"/>
                <geom name="link4" fromto="0 0 0.39 0 0 0.42" size="0.045"/>

                <body name="link5" pos="0 0 0.4318" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <joint name="J5" armature="0.1706920512" range="-100 100"/>
                  <inertial pos="0 0 0" quat="0.7071067811865476 -0.7071067811865476 0 0"
                            mass="0.34" diaginertia="0.3e-3 0.4e-3 0.3e-3"/>
                  <geom name="link5" fromto="0 0 -0.04 0 0 0.04" size="0.04"/>

                  <body name="link6" quat="0.7071067811865476 -0.7071067811865476 0 0">
                    <joint name="J6" armature="0.1940847513" range="-266 266"/>
                    <inertial pos="0 0 0.032" mass="0.09" diaginertia="0.15e-3 0.15e-3 0.04e-3"/>
                    <geom name="link6" fromto="0 0 0.02 0 0 0.05625" size="0.03"/>
                    <geom name="camera_body" fromto="0.08 0 0.07 0.08 0 0.105" size="0.025" rgba="0.2 0.2 0.2 1"/>
                    <site name="ee" pos="0 0 0.05625"/>
                    <site name="camera" pos="0.08 0 0.11625" rgba="0 0 1 1"/>
                    <camera name="camera" pos="0.08 0 0.11625" quat="0 1 0 0" fovy="60"/>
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
    <motor name="J1" joint="J1" gear="1" ctrllimited="false"/>
    <motor name="J2" joint="J2" gear="1" ctrllimited="false"/>
    <motor name="J3" joint="J3" gear="1" ctrllimited="false"/>
    <motor name="J4" joint="J4" gear="1" ctrllimited="false"/>
    <motor name="J5" joint="J5" gear="1" ctrllimited="false"/>
    <motor name="J6" joint="J6" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
