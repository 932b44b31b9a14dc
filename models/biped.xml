<!--
  bipedjax biped: the MathWorks "walking robot" of the paper (robotParametersRL.m), in MJCF.

  Frame: x forward, y to the robot's left, z up. Lengths in metres, masses in kilograms.

  Geometry and mass follow the example (see ../shared/REFERENCE.md):
    torso      box 5 x 8 x 8 cm (x, y, z), density 500 kg/m^3        -> 0.160 kg
    upper leg  cylinder length 10 cm, radius 0.75 cm, density 1000      -> 0.0177 kg
    lower leg  cylinder length 10 cm, radius 0.75 cm, density 1000      -> 0.0177 kg
    foot       box 5 x 4 x 1 cm, density 1000                           -> 0.020 kg
    total about 0.271 kg; the hips sit at the torso's bottom face, flush with its sides.
  The leg density is not given in the example; 1000 kg/m^3 (the foot's) is our choice.

  Joints: hip, knee and ankle of each leg are hinges in the sagittal plane, all about -y, so
  a positive angle swings the link forward (hip flexion, knee hyperextension, toes up).
  Joint damping 1 N m s/rad and stiffness 0 as in the example.

  Actuators: 6 torque motors with ctrl in [-1, 1] and gear 3, so the torque is 3 N m * ctrl.
  They are declared in the action order: right ankle, knee, hip, then left ankle, knee, hip.

  Deviations from the example, and why:
  - Physics step 5 ms with the implicitfast integrator: the joint damping (1 N m s/rad on links
    of ~1e-4 kg m^2, a time constant of ~0.1 ms) is integrated implicitly, which keeps this very
    light, strongly damped robot stable at a step 50x longer than an explicit scheme allows.
  - armature 3e-3 kg m^2 on each hinge (a geared motor's reflected rotor inertia, ~30x the lower
    leg's own inertia about the knee). With the Newton solver capped at 2 iterations for speed,
    lighter joints leave the constraint problem ill-conditioned: random-torque episodes blew up
    (32 of 32 at 1e-4, 1 of 32 at 1e-3, 0 of 64 at 3e-3 in MuJoCo C). The joints' speed is still
    set by the damping (3 N m / 1 N m s = 3 rad/s), reached within I/b = 3 ms, an eighth of Ts.
  - Joint limits use MuJoCo's soft limits (timeconst 20 ms) instead of the example's
    1e4 N m/rad spring, which on these inertias would need a microsecond step.
  - Contact: the example's 500 N/m and 50 N s/m, taken per unit robot mass, become MuJoCo's
    direct solref form (-stiffness, -damping) in 1/s^2 and 1/s: 500/0.271 ~ 1850 for the
    stiffness. The damping would map to 185/s, but at our 5 ms step that is b dt ~ 0.93 and
    made the feet chatter (contacts flickering on and off after landing); we use 100/s, a
    damping ratio of 100 / (2 sqrt(1850)) ~ 1.16, which settles in one or two control steps.
    Friction: MuJoCo has one coefficient; 0.8 lies between the example's kinetic 0.7 and
    static 0.9. bipedjax/envs/randomize.py perturbs these pair values per env.
  - Only the feet touch the floor: every geom has contype = conaffinity = 0 and the two
    foot-floor contacts are explicit pairs (4 contact points each, box against plane).
  - Solver: Newton with 3 iterations of 6 line-search steps, the fewest at which MJX still follows
    MuJoCo C (tests/test_fidelity.py; studies/solver_sweep/), for speed on MJX.
-->
<mujoco model="bipedjax_biped">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" solver="Newton"
          iterations="3" ls_iterations="6" gravity="0 0 -9.80665">
    <flag eulerdamp="disable"/>
  </option>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.35 0.4 0.45"
             width="256" height="256" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="grid" texture="grid" texrepeat="20 20" texuniform="true"/>
    <material name="torso" rgba="0.85 0.55 0.2 1"/>
    <material name="right" rgba="0.2 0.45 0.85 1"/>
    <material name="left" rgba="0.85 0.25 0.3 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" density="1000"/>
    <joint type="hinge" axis="0 -1 0" damping="1" stiffness="0" armature="0.003" limited="true"/>
    <motor gear="3" ctrlrange="-1 1" ctrllimited="true"/>
    <default class="thigh">
      <geom type="cylinder" size="0.0075 0.05" pos="0 0 -0.05"/>
    </default>
    <default class="shank">
      <geom type="cylinder" size="0.0075 0.05" pos="0 0 -0.05"/>
    </default>
    <default class="foot">
      <geom type="box" size="0.025 0.02 0.005" pos="0 0 -0.005"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"/>

    <!-- Torso centre 0.22 m up: hips 0.18 m up (the example's initial height), knees bent. -->
    <body name="torso" pos="0 0 0.22">
      <freejoint name="root"/>
      <camera name="track" mode="trackcom" pos="0.25 -0.9 0.1" xyaxes="1 0 0 0 0.1 1"/>
      <geom name="torso" type="box" size="0.025 0.04 0.04" density="500" material="torso"/>

      <body name="right_thigh" pos="0 -0.0325 -0.04">
        <joint name="right_hip" range="-90 90"/>
        <geom name="right_thigh" class="thigh" material="right"/>
        <body name="right_shank" pos="0 0 -0.1">
          <joint name="right_knee" range="-140 0"/>
          <geom name="right_shank" class="shank" material="right"/>
          <body name="right_foot" pos="0 0 -0.1">
            <joint name="right_ankle" range="-45 45"/>
            <geom name="right_foot" class="foot" material="right"/>
          </body>
        </body>
      </body>

      <body name="left_thigh" pos="0 0.0325 -0.04">
        <joint name="left_hip" range="-90 90"/>
        <geom name="left_thigh" class="thigh" material="left"/>
        <body name="left_shank" pos="0 0 -0.1">
          <joint name="left_knee" range="-140 0"/>
          <geom name="left_shank" class="shank" material="left"/>
          <body name="left_foot" pos="0 0 -0.1">
            <joint name="left_ankle" range="-45 45"/>
            <geom name="left_foot" class="foot" material="left"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="right_foot_floor" geom1="floor" geom2="right_foot" condim="3"
          friction="0.8 0.8 0.005 0.0001 0.0001" solref="-1850 -100"/>
    <pair name="left_foot_floor" geom1="floor" geom2="left_foot" condim="3"
          friction="0.8 0.8 0.005 0.0001 0.0001" solref="-1850 -100"/>
  </contact>

  <actuator>
    <motor name="right_ankle" joint="right_ankle"/>
    <motor name="right_knee" joint="right_knee"/>
    <motor name="right_hip" joint="right_hip"/>
    <motor name="left_ankle" joint="left_ankle"/>
    <motor name="left_knee" joint="left_knee"/>
    <motor name="left_hip" joint="left_hip"/>
  </actuator>
</mujoco>
