<!--
  rem2d-mj scene: everything about the world that does not depend on the creature.
  Python (rem2d_mj/mjcf.py) adds the terrain heightfield data, the creature's bodies, joints
  and actuators, and sets only blueprint-dependent values (sizes, poses, masses, names).
  Units SI; angles in radians; x forward, z up; planar angles are about -y (counter-clockwise
  as seen by the side camera, which looks along +y), like Box2D's angles in the original.
-->
<mujoco model="rem2d">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <!-- 512 KB of arena per MjData: 20-module creatures on the terrain were measured to use at most
       about 100 KB (the default, 13 MB, would make the reused data pool cost GBs). -->
  <size memory="512K"/>

  <!-- Gravity -10 m/s^2 and one 0.02 s physics step per 50 Hz control step, as the original's
       Box2D world: MuJoCo's semi-implicit Euler step then integrates a short creature in flight
       as Box2D's does (joint angles and root pose agree to about 1e-3 until the first contact; long
       chains of saturated motors part sooner; see docs/fidelity.md). rem2d_mj.simulation.SimConfig.timestep replaces the value for a study
       (any divisor of 0.02 s); the model a run writes carries the value it was simulated with.
       The solver runs to convergence (Box2D ran 180 velocity iterations), so the motors, joint
       limits and contacts below act as hard constraints. -->
  <!-- Two flags that only save time, with the same simulation bit for bit (tests/test_settings.py):
       sleep is on for its static-body optimisation alone (the ground's boxes are posed once per
       MjData instead of at every step, a fifth of a physics step here; nothing may fall asleep:
       rem2d_mj.mjcf gives the creature's root and its clock bodies sleep="never"); island
       discovery is off (a creature and its clocks, tied by the motor tendons, are one island, so
       finding islands at every step found nothing to split). -->
  <option timestep="0.02" integrator="implicitfast" gravity="0 0 -10" iterations="50"
          ls_iterations="20" tolerance="1e-10">
    <flag sleep="enable" island="disable"/>
  </option>
  <!-- Impacts as Box2D resolves them (rem2d_mj/impacts.py): a physics step after which a module is
       more than 0.01 m below its resting distance from the ground (Box2D's time-of-impact trigger)
       is taken again as 4 sub-steps. [substeps, depth (m)]; substeps 1 switches it off. -->
  <!-- Contacts with Box2D's skin (rem2d_mj/impacts.py, contact_skin): within its top 0.005 m a
       contact (made at the geom margin, the skins' distance) stops the approach and has no
       position feedback; below that, its resting distance, it pushes back as a hard constraint.
       [skin (m)]; 0 (or no such numeric) makes the margin the resting distance. -->
  <!-- Steps in flight against a joint limit (rem2d_mj/impacts.py, momentum_rule): a physics step
       whose position stage at its start has no contact and a joint at or past its limit is taken
       whole and checked by the impact rule; unless that takes it again, the root's velocities are
       changed so that the creature keeps the momentum Box2D's step keeps (its centre of mass's
       velocity plus gravity's step, its angular momentum about the centre of mass), which MuJoCo's
       joint-coordinate step does not keep for a chain turning fast against its limits. [1]; 0 (or
       no such numeric) switches it off. (rem2d_flight = [substeps], the rule before it, took such
       steps as sub-steps; a model carries one or the other.) -->
  <custom>
    <numeric name="rem2d_impacts" data="4 0.01"/>
    <numeric name="rem2d_skin" data="0.005"/>
    <numeric name="rem2d_momentum" data="1"/>
  </custom>
  <visual>
    <global offwidth="1280" offheight="720" azimuth="90" elevation="0"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <rgba haze="0.9 0.9 1.0 1"/>
  </visual>

  <default>
    <!-- "Hard" constraints: a time constant below two timesteps, which MuJoCo's refsafe rule raises
         to exactly two timesteps: the stiffest stable setting, which removes a velocity error in one
         step (as Box2D's velocity solver does) and a penetration in a few. Impedance close to 1 leaves
         almost no constraint softness. The values hold at any timestep. -->
    <!-- Modules touch the terrain but never each other (the paper excludes module-module
         collisions): module contype 2 / conaffinity 1, terrain contype 1 / conaffinity 2.
         Friction 0.5 is the original's effective module-ground friction sqrt(0.1 * 2.5);
         restitution is 0 there and here (critically damped contacts). -->
    <default class="module">
      <geom contype="2" conaffinity="1" condim="3" friction="0.5 0.005 0.0001" group="2"
            solref="1e-6 1" solimp="0.99 0.999 0.001 0.5 2"/>
      <!-- Joint limits +-pi/2 about the build pose, as the original's revolute joints. -->
      <joint type="hinge" axis="0 -1 0" limited="true" range="-1.5707963267948966 1.5707963267948966"
             armature="0" damping="0" solreflimit="1e-6 1" solimplimit="0.99 0.999 0.001 0.5 2"/>
      <!-- Contact distance as Box2D's: its polygons and edges carry a 0.01 m skin each, so it
           makes a box's contact with the ground 0.02 m away and a circle's (no skin) 0.01 m away,
           and its solver lets a contact sink 0.005 m (linear slop) before it pushes back: a box
           rests 0.015 m above the ground and a circle 0.005 m. A contact is made within this
           margin; rem2d_skin (below) makes its top 0.005 m the part where it only stops the
           approach. -->
      <default class="rectangle">
        <geom type="box" margin="0.02"/>
      </default>
      <default class="disc">
        <geom type="cylinder" margin="0.01"/>
      </default>
    </default>
    <!-- The joint motor, as the original's Box2D revolute motor: a velocity constraint that applies
         any torque up to 50 N m to make the joint turn at its commanded speed. In MuJoCo: a fixed
         tendon (hinge angle minus the angle of a "clock" joint) whose friction loss is 50 N m, so
         the solver holds the hinge's speed equal to the clock's unless that needs more than 50 N m.
         Each control step, rem2d_mj.servo sets the clock's speed to 1.9 (target - angle) rad/s, as
         the original sets motorSpeed. The clock is a separate body on the world with a large
         inertia (rem2d_mj.mjcf.CLOCK_INERTIA), so the motor's reaction turns it by next to nothing
         and the creature feels the torque on the parent and the child only, as from a motor
         between them. -->
    <default class="servo">
      <tendon frictionloss="50" solreffriction="1e-6 1" solimpfriction="0.9999 0.9999 0.001 0.5 2"/>
    </default>
    <default class="clock">
      <joint type="hinge" axis="0 1 0" limited="false" armature="0" damping="0"/>
    </default>
    <!-- The ground the creatures touch: one box per straight run of the terrain polyline, its top
         face on the polyline (the original's chain of Box2D edges). Not drawn (group 3). -->
    <default class="terrain">
      <geom type="box" contype="1" conaffinity="2" condim="3" friction="0.5 0.005 0.0001"
            solref="1e-6 1" solimp="0.99 0.999 0.001 0.5 2" material="ground" group="3"/>
    </default>
    <!-- The ground as drawn: a heightfield whose columns are the terrain points (no contacts). -->
    <default class="terrain_surface">
      <geom contype="0" conaffinity="0" material="ground" group="0"/>
    </default>
  </default>

  <asset>
    <texture name="sky" type="skybox" builtin="flat" rgb1="0.9 0.9 1.0" rgb2="0.9 0.9 1.0" width="32" height="32"/>
    <material name="ground" rgba="0.4 0.6 0.3 1"/>
    <material name="wall" rgba="0.1 0.2 0.9 0.7"/>
    <material name="flag" rgba="0.9 0.2 0.0 1"/>
    <!-- Modules are coloured by template index with viridis(i / 7), as the original colours
         them by node type; nodes without a template get a neutral colour per shape. -->
    <material name="template0" rgba="0.267 0.005 0.329 1"/>
    <material name="template1" rgba="0.275 0.195 0.496 1"/>
    <material name="template2" rgba="0.212 0.360 0.552 1"/>
    <material name="template3" rgba="0.153 0.497 0.558 1"/>
    <material name="template4" rgba="0.122 0.633 0.530 1"/>
    <material name="template5" rgba="0.289 0.758 0.428 1"/>
    <material name="template6" rgba="0.627 0.855 0.223 1"/>
    <material name="template7" rgba="0.993 0.906 0.144 1"/>
    <material name="rectangle" rgba="0.5 0.5 0.5 1"/>
    <material name="disc" rgba="0.85 0.85 0.85 1"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="0 -10 30" dir="0 0.3 -1" diffuse="0.4 0.4 0.4"/>
    <!-- The wall of death: drawn only (no contacts, no mass); the simulation moves it. -->
    <body name="wall" mocap="true" pos="0 0 0">
      <geom name="wall" type="box" size="0.03 0.6 40" pos="0 0 10" contype="0" conaffinity="0"
            material="wall" group="1"/>
    </body>
    <!-- The original's start flag (drawn only) at 3 terrain steps, 50/30 m tall. -->
    <geom name="flag_pole" type="box" size="0.02 0.02 0.8333" pos="1.4 0 5.8333" contype="0"
          conaffinity="0" material="flag" group="1"/>
    <geom name="flag" type="box" size="0.4167 0.01 0.25" pos="1.8167 0 6.4167" contype="0"
          conaffinity="0" material="flag" group="1"/>
  </worldbody>
</mujoco>
