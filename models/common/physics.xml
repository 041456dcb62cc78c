<!-- Shared solver settings for the memetic-mj models (see README, "Physics: cost and fidelity").
     12.5 ms steps (8 per 0.1 s control step), implicitfast for the steering servos and
     wheel-speed actuators, pyramidal friction cones with impratio 1. The sweep of
     `memetic-mj validate --sweep` (results/validation/physics_sweep.csv) found 12.5 ms to keep
     the validated fidelity once the wheels' spin armature is 0.3 and the steering servos are
     kp 100, kv 1.5 (truck_trailer.xml); 5 ms was the first wave's step. Elliptic cones, higher impratio,
     higher friction and stiffer steering servos were all further from the kinematic model. -->
<mujoco>
  <option timestep="0.0125" integrator="implicitfast" cone="pyramidal" impratio="1"/>
</mujoco>
