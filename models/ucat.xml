<!--
U-CAT, the four-fin turtle-like underwater robot (Remmas, Chemori, Kruusmaa 2023), in MuJoCo.

MuJoCo frames (z up): world x north, y west, z up (water surface z = 0); body x forward, y port,
z up. The Fossen/NED description of every number is in ucat_twin/plant/mjcf.py and
ucat_twin/core/params.py; ucat_twin.plant.mjcf.build_spec rewrites every parameter-derived number
below from the parameters, so this file is the structure plus the HullParams/FinParams field
defaults, i.e. the lab_sim parameter set (tests/test_twin_fins.py checks they agree). The default
plant of a scenario, the derived set (ucat_twin/core/paramsets.py), is written over it the same way.

Bodies: "anchor" (mocap), "hull" (ball joint + three body-axis slides = 6 dofs; explicit inertia:
geoms carry no mass), "cob" (a 1 g carrier of the
buoyancy at the centre of buoyancy, 0.02 m above the centre of gravity, via gravcomp), and four
fins FR, RR, RL, FL on unlimited hinges. Each fin body frame: x = from the hinge axis out along the
blade's chord, y = -(hinge axis a_i of Eq. 5's geometry), z = blade normal; hinge angle = fin angle
phi_i of Eq. 4. Fluid forces only from the geoms with fluidshape="ellipsoid": the hull's
calibration ellipsoid (group 4, hidden), the blades, and the carrier's (all coefficients zero).
Drive per fin: "servo" (integrator: activation = angle set-point, ctrl = its rate; kp) plus
"damper" (velocity servo kv (ctrl - qdot), ctrl = the same rate: velocity feed-forward).
-->
<mujoco model="ucat">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" density="997" viscosity="0.00089" gravity="0 0 -9.81" integrator="Euler"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
    <default class="fluid">
      <geom type="ellipsoid" contype="0" conaffinity="0" group="4" mass="0" rgba="0.2 0.6 1 0.15"/>
    </default>
    <default class="blade">
      <geom type="box" contype="0" conaffinity="0" group="1" mass="0" rgba="0.15 0.15 0.17 1"
            fluidshape="ellipsoid" fluidcoef="0.6 0.02 1.5 1.0 0.0"/>
    </default>
    <default class="hinge">
      <joint type="hinge" axis="0 -1 0" armature="0.0145" damping="0" limited="false" actuatorfrcrange="-10 10"/>
    </default>
  </default>

  <worldbody>
    <!-- "anchor": a mocap frame that the twin moves to the hull at every control tick, so that the
         hull's translational dofs (slides along the BODY axes, after the ball joint) always start
         the tick at zero: their armature is then the body-frame added mass, exactly. -->
    <body name="anchor" mocap="true" pos="0 0 -0.3">
    <body name="hull">
      <joint name="attitude" type="ball" limited="false" armature="0"/>
      <joint name="surge" type="slide" axis="1 0 0" limited="false" armature="40"/>
      <joint name="sway" type="slide" axis="0 1 0" limited="false" armature="21"/>
      <joint name="heave" type="slide" axis="0 0 1" limited="false" armature="149"/>
      <inertial pos="0 0 0" mass="18.599" diaginertia="0.14797867 0.45630574 0.49378761"/>
      <!-- visual hull (also the collision shape against the pool); 0.56 x 0.33 x 0.20 m -->
      <geom name="hull_shell" type="ellipsoid" size="0.28 0.165 0.10" group="1" mass="0"
            contype="1" conaffinity="1" rgba="0.95 0.55 0.12 1"/>
      <geom name="hull_nose" class="visual" type="sphere" size="0.035" pos="0.255 0 0.02" rgba="0.1 0.1 0.12 1"/>
      <geom name="hull_deck" class="visual" type="ellipsoid" size="0.16 0.09 0.03" pos="-0.02 0 0.085" rgba="0.85 0.85 0.88 1"/>
      <!-- calibration ellipsoid of the hull's fluid forces (see HullParams.fluid_semi_axes) -->
      <geom name="hull_fluid" class="fluid" size="0.28 0.14 0.0453" fluidshape="ellipsoid" fluidcoef="2.665 0 1.494 0 0"/>

      <body name="cob" pos="0 0 0.02" gravcomp="18650.968399592253">
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/>
        <geom name="cob_fluid" class="fluid" type="sphere" size="0.001" fluidshape="ellipsoid" fluidcoef="0 0 0 0 0"/>
      </body>

      <body name="fin_FR" pos="0.226 -0.096 0" quat="0.25881905 0 0 -0.96592583" gravcomp="1">
        <joint name="hinge_FR" class="hinge"/>
        <inertial pos="0.1 0 0" mass="0.1" diaginertia="2.703e-4 8.3633333e-5 3.5333333e-4"/>
        <geom name="root_FR" class="visual" type="capsule" size="0.008 0.09" quat="0.70710678 0.70710678 0 0" rgba="0.3 0.3 0.32 1"/>
        <geom name="blade_FR" class="blade" pos="0.1 0 0" size="0.05 0.09 0.003"/>
      </body>
      <body name="fin_RR" pos="-0.226 -0.096 0" quat="0.96592583 0 0 -0.25881905" gravcomp="1">
        <joint name="hinge_RR" class="hinge"/>
        <inertial pos="0.1 0 0" mass="0.1" diaginertia="2.703e-4 8.3633333e-5 3.5333333e-4"/>
        <geom name="root_RR" class="visual" type="capsule" size="0.008 0.09" quat="0.70710678 0.70710678 0 0" rgba="0.3 0.3 0.32 1"/>
        <geom name="blade_RR" class="blade" pos="0.1 0 0" size="0.05 0.09 0.003"/>
      </body>
      <body name="fin_RL" pos="-0.226 0.096 0" quat="0.96592583 0 0 0.25881905" gravcomp="1">
        <joint name="hinge_RL" class="hinge"/>
        <inertial pos="0.1 0 0" mass="0.1" diaginertia="2.703e-4 8.3633333e-5 3.5333333e-4"/>
        <geom name="root_RL" class="visual" type="capsule" size="0.008 0.09" quat="0.70710678 0.70710678 0 0" rgba="0.3 0.3 0.32 1"/>
        <geom name="blade_RL" class="blade" pos="0.1 0 0" size="0.05 0.09 0.003"/>
      </body>
      <body name="fin_FL" pos="0.226 0.096 0" quat="0.25881905 0 0 0.96592583" gravcomp="1">
        <joint name="hinge_FL" class="hinge"/>
        <inertial pos="0.1 0 0" mass="0.1" diaginertia="2.703e-4 8.3633333e-5 3.5333333e-4"/>
        <geom name="root_FL" class="visual" type="capsule" size="0.008 0.09" quat="0.70710678 0.70710678 0 0" rgba="0.3 0.3 0.32 1"/>
        <geom name="blade_FL" class="blade" pos="0.1 0 0" size="0.05 0.09 0.003"/>
      </body>
    </body>
    </body>
  </worldbody>

  <actuator>
    <intvelocity name="servo_FR" joint="hinge_FR" kp="400"/>
    <intvelocity name="servo_RR" joint="hinge_RR" kp="400"/>
    <intvelocity name="servo_RL" joint="hinge_RL" kp="400"/>
    <intvelocity name="servo_FL" joint="hinge_FL" kp="400"/>
    <velocity name="damper_FR" joint="hinge_FR" kv="5"/>
    <velocity name="damper_RR" joint="hinge_RR" kv="5"/>
    <velocity name="damper_RL" joint="hinge_RL" kv="5"/>
    <velocity name="damper_FL" joint="hinge_FL" kv="5"/>
  </actuator>
</mujoco>
