<!-- Shared look: materials, textures, and offscreen buffer size for rendering. -->
<mujoco>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.36 0.38" rgb2="0.26 0.29 0.31" width="512" height="512" mark="edge" markrgb="0.5 0.5 0.5"/>
    <material name="grid" texture="grid" texrepeat="40 40" reflectance="0.05"/>
    <material name="truck" rgba="0.85 0.35 0.15 1"/>
    <material name="trailer" rgba="0.25 0.5 0.8 1"/>
    <material name="rubber" rgba="0.1 0.1 0.1 1"/>
    <material name="steel" rgba="0.6 0.6 0.6 1"/>
    <material name="goal" rgba="0.2 0.8 0.3 0.6"/>
  </asset>
</mujoco>
