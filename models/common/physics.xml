<!-- Shared solver settings for the memetic-mj models (see README, "Physics choices").
     5 ms steps (20 per 0.1 s control step), implicitfast for the stiff steering servos and
     wheel-speed actuators, pyramidal friction cones with impratio 1: in a sweep against the
     kinematic baseline (README) this gave the smallest 1 s horizon errors; elliptic cones,
     higher impratio, higher friction and stiffer steering servos were all further off. -->
<mujoco>
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal" impratio="1"/>
</mujoco>
