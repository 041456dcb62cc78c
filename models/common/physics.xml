<!-- Shared solver settings for the memetic-mj models (see README, "Physics: cost and fidelity").
     25 ms steps (4 per 0.1 s control step), implicitfast for the steering servos and
     wheel-speed actuators, pyramidal friction cones with impratio 1. At 25 ms the rig keeps every
     bound of `memetic-mj validate` once the wheels' spin armature is 0.45 (the undriven front
     wheels' 0.1), the steering servos kp 100, kv 2.6 and the drive kv 60 (truck_trailer.xml;
     benchmarks/rig_candidates.py, results/validation/rig_candidates.csv): 1.7x cheaper per control
     step than the 12.5 ms rig it replaced (models/rig_12p5ms/, which the regimes, fleets_rig and
     transfer studies ran on). 5 ms was the first wave's step. Elliptic cones, higher impratio,
     higher friction, stiffer steering servos and the constraint solver's settings were all further
     from the kinematic model or no cheaper. -->
<mujoco>
  <option timestep="0.025" integrator="implicitfast" cone="pyramidal" impratio="1"/>
</mujoco>
