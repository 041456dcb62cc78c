<!-- Shared solver settings for the memetic-mj models (see README, "Physics choices"). -->
<mujoco>
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="10"/>
</mujoco>
