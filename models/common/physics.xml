<!-- Shared solver settings for the memetic-mj models (see README, "Physics: cost and fidelity").
     10 ms steps (10 per 0.1 s control step), implicitfast for the stiff steering servos and
     wheel-speed actuators, pyramidal friction cones with impratio 1. The sweep of
     `memetic-mj validate --sweep` (results/validation/physics_sweep.csv) found 10 ms to keep the
     validated fidelity once the wheels' spin armature is 0.3 and the steering servos' damping
     is 3 (truck_trailer.xml); 5 ms was the first wave's step. Elliptic cones, higher impratio,
     higher friction and stiffer steering servos were all further from the kinematic model. -->
<mujoco>
  <option timestep="0.01" integrator="implicitfast" cone="pyramidal" impratio="1"/>
</mujoco>
