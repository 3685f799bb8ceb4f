<!--
  odrc AUV hull for MuJoCo (issue 3).  Loaded by odrc.plant.load_model(); the plant overrides
  timestep, integrator, servo gains, seabed depth and start pose from its PlantConfig.

  World frame: x = North, y = West, z = Up (NWU), metres; the free surface is z = 0 and the
  seabed plane sits at z = -seabed_depth.  NED = diag(1, -1, -1) NWU, so the NED heading is
  psi = -(MuJoCo yaw about +z): psi > 0 turns to starboard, clockwise seen from above.
  Body frame: x forward, y port, z up (FLU); FRD = diag(1, -1, -1) FLU.

  Hull body "hull": free joint, COM at the body origin, principal axes = body axes.
    mass 6783.1 kg, length 5.72 m (Table 2).
    Iz = Iy = 13870.8 kg m^2 = m (0.25 L)^2, odrc.model.default_yaw_inertia() (body of
      revolution, so pitch = yaw).
    Ix = 1249.0 kg m^2 = m R^2 / 2 with R = 0.6068 m, the radius of the cylinder of length L
      that displaces m / rho = 6.618 m^3 (neutral buoyancy).
  Centre of buoyancy: site "buoyancy" at (0, 0, BG) FLU, BG = 0.02 m above the COM (Fossen's
    REMUS 100 value; roll period 6.1 s).  The 6-DOF plant (PlantConfig.dof = 6) reads BG from
    this site (odrc.plant.kernel.parameters), the one place it is set: its roll and pitch
    restoring B BG and the lever of the strip-theory wave loads, which act on the hull axis.
  These are rigid-body values only: added mass and all hydrodynamics come from the plant's
  callback (odrc.plant.hydro), which prescribes the hull's accelerations exactly.

  Rudder body "rudder": hinge "rudder" on the body axis at the stern, axis = body z DOWN
  (0 0 -1 in FLU) so that a positive joint angle is the paper's positive delta_r for Table 2
  (trailing edge to port: Y'd > 0 pushes the stern to starboard, N'd < 0 turns the bow to
  port).  Its COM is on the hinge and its mass/inertia are tiny (1e-3 kg, 1e-5 kg m^2), so
  its coupling into the hull is negligible; the servo's inertia is joint armature (1 kg m^2),
  which MuJoCo adds to the diagonal of M only and which therefore does not couple either.
  Servo: intvelocity-type actuator "rudder_servo": ctrl = setpoint rate (ctrlrange = +-rate
  limit), act = integrated setpoint (actrange = +-angle limit), torque kp (act - q), plus
  joint damping c (implicit under Euler).  kp = J / dt^2, c = 2 J / dt (critically damped,
  omega_n = 1 / dt); the values below are for dt = 0.004 s and the plant rescales them.
-->
<mujoco model="odrc_auv">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" integrator="RK4" gravity="0 0 -9.81" density="0" viscosity="0"
          magnetic="2.0e-5 0 -4.5e-5"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.35 0.35 0.4" diffuse="0.6 0.6 0.6"/>
    <map znear="0.05" zfar="500"/>
  </visual>

  <asset>
    <texture name="sand" type="2d" builtin="checker" rgb1="0.55 0.5 0.38" rgb2="0.5 0.45 0.34"
             width="256" height="256" mark="edge" markrgb="0.4 0.36 0.28"/>
    <material name="seabed" texture="sand" texrepeat="40 40" reflectance="0"/>
    <material name="hull" rgba="0.95 0.75 0.1 1"/>
    <material name="fin" rgba="0.15 0.15 0.18 1"/>
    <material name="rudder" rgba="0.85 0.15 0.1 1"/>
    <material name="water" rgba="0.2 0.45 0.75 0.25"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 30" dir="0 0 -1" directional="true"/>
    <geom name="seabed" type="plane" pos="0 0 -20" size="400 400 1" material="seabed"
          contype="1" conaffinity="1" friction="0.6 0.005 0.0001"/>
    <geom name="surface" type="plane" pos="0 0 0" size="400 400 1" material="water"
          contype="0" conaffinity="0" group="1"/>

    <body name="hull" pos="0 0 -5">
      <freejoint name="hull"/>
      <inertial pos="0 0 0" mass="6783.1" diaginertia="1249.0 13870.8 13870.8"/>
      <camera name="chase" mode="track" pos="-14 -8 4" xyaxes="0.5 -0.866 0 0.2 0.115 0.97"/>
      <!-- collision: capsule of radius 0.6 m and overall length 5.72 m (kept: the shallow
           scenario's 0.4 m keel clearance is measured against it) -->
      <geom name="hull_collision" type="capsule" fromto="-2.26 0 0 2.26 0 0" size="0.6"
            group="3" rgba="1 1 1 0.1" contype="1" conaffinity="1" friction="0.6 0.005 0.0001"/>
      <!-- visual: the neutral prolate spheroid of odrc.hull_geometry (semi-axes 2.86 m and
           0.7432 m: it displaces m / rho), the body the strip theory integrates over; sail,
           stern planes and fixed fin -->
      <geom name="hull_visual" type="ellipsoid" size="2.86 0.7432 0.7432" material="hull"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="sail" type="box" pos="0.9 0 0.95" size="0.45 0.06 0.25" material="fin"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="stern_planes" type="box" pos="-2.35 0 0" size="0.2 0.75 0.02" material="fin"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="upper_fin" type="box" pos="-2.35 0 0.35" size="0.2 0.02 0.3" material="fin"
            contype="0" conaffinity="0" mass="0"/>
      <site name="imu" pos="0 0 0" size="0.05"/>
      <site name="buoyancy" pos="0 0 0.02" size="0.05"/>

      <body name="rudder" pos="-2.72 0 -0.45">
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-5 1e-5 1e-5"/>
        <joint name="rudder" type="hinge" axis="0 0 -1" armature="1.0" damping="500"/>
        <geom name="rudder_blade" type="box" pos="-0.2 0 0" size="0.2 0.02 0.3"
              material="rudder" contype="0" conaffinity="0" mass="0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- intvelocity written out as a general actuator so that actearly can be set: the
         torque uses the setpoint after this step's integration (no extra step of lag) -->
    <general name="rudder_servo" joint="rudder" dyntype="integrator" gaintype="fixed"
             gainprm="62500" biastype="affine" biasprm="0 -62500 0" actearly="true"
             ctrlrange="-0.2617993877991494 0.2617993877991494"
             actrange="-0.6108652381980153 0.6108652381980153"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accel" site="imu"/>
    <magnetometer name="mag" site="imu"/>
    <framequat name="quat" objtype="body" objname="hull"/>
    <framepos name="pos" objtype="body" objname="hull"/>
    <velocimeter name="vel" site="imu"/>
    <framelinvel name="linvel" objtype="body" objname="hull"/>
    <jointpos name="rudder" joint="rudder"/>
  </sensor>
</mujoco>
