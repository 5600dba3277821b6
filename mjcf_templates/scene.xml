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

  <!-- Gravity -10 m/s^2 as in the original's Box2D world. Timestep and substeps were chosen by
       the stability study in docs/performance.md: 0.01 s physics, 2 substeps per 0.02 s control
       step (the original's 50 Hz). implicitfast integrates the servo damping implicitly. -->
  <option timestep="0.01" integrator="implicitfast" gravity="0 0 -10" iterations="30"
          ls_iterations="10" tolerance="1e-8"/>

  <visual>
    <global offwidth="1280" offheight="720" azimuth="90" elevation="0"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <rgba haze="0.9 0.9 1.0 1"/>
  </visual>

  <default>
    <!-- Modules touch the terrain but never each other (the paper excludes module-module
         collisions): module contype 2 / conaffinity 1, terrain contype 1 / conaffinity 2.
         Friction 0.5 is the original's effective module-ground friction sqrt(0.1 * 2.5). -->
    <default class="module">
      <geom contype="2" conaffinity="1" condim="3" friction="0.5 0.005 0.0001" group="2"/>
      <!-- Joint limits +-pi/2 about the build pose, as the original's revolute joints. -->
      <joint type="hinge" axis="0 -1 0" limited="true" range="-1.5707963267948966 1.5707963267948966"
             armature="0.001" damping="0"/>
      <!-- The original's servo is a velocity motor: speed 1.9 (target - angle) rad/s with at most
           50 N m. A position actuator with kp = 1.9 kv gives force kv (1.9 (target - q) - qdot),
           clipped to +-50 N m. kv = 10 N m s/rad was chosen by the timestep study
           (docs/performance.md): stiffer servos (kv = 40) track the speed more tightly but their
           implicit damping behaves differently at 0.01 s than at finer steps, and evolution
           exploits that (+19 % fitness); at kv = 10 the 0.01 s and 0.0025 s results agree. -->
      <position kp="19" kv="10" forcelimited="true" forcerange="-50 50"
                ctrllimited="true" ctrlrange="-1.5707963267948966 1.5707963267948966"/>
    </default>
    <default class="terrain">
      <geom contype="1" conaffinity="2" condim="3" friction="0.5 0.005 0.0001" material="ground" group="0"/>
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
