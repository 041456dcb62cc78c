<!--
  memetic-mj: truck with a hinged trailer for the trailer-backing task (Hougen et al., Sec. 3).

  This file is the single source of truth for the rig's geometry. The kinematic baseline reads
  wheelbase, hitch offset, trailer length, rear overhang, track width and wheel radius from the
  named sites and bodies below (memetic_mj/geometry.py), so the two backends cannot drift apart.

  Frames: the truck body's origin is the centre of its rear axle, x forward, z up. The trailer
  body's origin is the hitch. All angles in radians.

  Only wheels touch the ground: every geom defaults to contype=conaffinity=0; tires are
  contype=1, the floor conaffinity=1, and the <contact> section excludes every body pair of the
  rig as well, so a change of defaults cannot make chassis, knuckles or trailer collide.
-->
<mujoco model="truck_trailer">
  <compiler angle="radian" autolimits="true"/>
  <include file="common/physics.xml"/>
  <include file="common/visual.xml"/>

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <default class="tire">
      <!-- A sphere tire: one point contact, cheap and robust; lateral friction well above 1
           keeps side slip small. -->
      <geom type="sphere" size="0.1" contype="1" conaffinity="0" condim="3" group="3"
            friction="1.5 0.005 0.0001" mass="0.5" priority="1"/>
    </default>
    <default class="wheel_visual">
      <geom type="cylinder" size="0.1 0.03" zaxis="0 1 0" material="rubber" mass="0"/>
    </default>
    <default class="spin">
      <joint type="hinge" axis="0 1 0" damping="0.001" armature="0.45"/>  <!-- as truck_trailer.xml (front wheels 0.1) -->
    </default>
    <default class="steer">
      <joint type="hinge" axis="0 0 1" range="-0.7854 0.7854" damping="0.5" armature="0.01"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="4 -4 12" dir="-0.3 0.3 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" size="40 40 0.1" material="grid" contype="0" conaffinity="1"
          condim="3" friction="1.5 0.005 0.0001" group="0"/>
    <!-- Goal marker: its radius is set from the task config at load time. -->
    <geom name="goal" type="cylinder" pos="0 0 0.002" size="1.0 0.002" material="goal" group="0"/>
    <site name="goal" pos="0 0 0" size="0.05" rgba="1 0.2 0.2 1"/>
    <camera name="top_down" pos="5 0 13" xyaxes="1 0 0 0 1 0" fovy="50"/>

    <body name="truck" pos="0 0 0.1">
      <freejoint name="truck_root"/>
      <camera name="follow" mode="trackcom" pos="3.5 -3.5 3.5" xyaxes="0.7071 0.7071 0 -0.4 0.4 0.8246"/>
      <inertial pos="0.5 0 0.15" mass="20" diaginertia="1.2 2.5 3.2"/>
      <geom name="truck_chassis" type="box" pos="0.5 0 0.2" size="0.72 0.28 0.08" material="truck"/>
      <geom name="truck_cab" type="box" pos="1.05 0 0.42" size="0.2 0.26 0.16" material="truck"/>
      <site name="rear_axle" pos="0 0 0" size="0.03"/>
      <site name="front_axle" pos="1.0 0 0" size="0.03"/>
      <site name="hitch" pos="0 0 0.12" size="0.04" rgba="0.9 0.9 0.1 1"/>

      <body name="rear_left_wheel" pos="0 0.3 0">
        <joint name="rear_left_spin" class="spin"/>
        <geom name="rear_left_tire" class="tire"/>
        <geom name="rear_left_hub" class="wheel_visual"/>
      </body>
      <body name="rear_right_wheel" pos="0 -0.3 0">
        <joint name="rear_right_spin" class="spin"/>
        <geom name="rear_right_tire" class="tire"/>
        <geom name="rear_right_hub" class="wheel_visual"/>
      </body>

      <body name="front_left_knuckle" pos="1.0 0.3 0">
        <joint name="front_left_steer" class="steer"/>
        <geom name="front_left_kingpin" type="capsule" fromto="0 0 0 0 0 0.12" size="0.015" mass="0.2" material="steel"/>
        <body name="front_left_wheel">
          <joint name="front_left_spin" class="spin" armature="0.1"/>
          <geom name="front_left_tire" class="tire"/>
          <geom name="front_left_hub" class="wheel_visual"/>
        </body>
      </body>
      <body name="front_right_knuckle" pos="1.0 -0.3 0">
        <joint name="front_right_steer" class="steer"/>
        <geom name="front_right_kingpin" type="capsule" fromto="0 0 0 0 0 0.12" size="0.015" mass="0.2" material="steel"/>
        <body name="front_right_wheel">
          <joint name="front_right_spin" class="spin" armature="0.1"/>
          <geom name="front_right_tire" class="tire"/>
          <geom name="front_right_hub" class="wheel_visual"/>
        </body>
      </body>

      <!-- Hitch: a yaw hinge on the rear axle (the uncalibrated reference rig of the ablation study;
           the calibrated rig puts it 0.1 m behind the axle, see README). Its range is wider than the task's +-90 deg jackknife limit so
           the limit is the task's, not the joint's. -->
      <body name="trailer" pos="0 0 0.12">
        <joint name="hitch" type="hinge" axis="0 0 1" range="-2.618 2.618" damping="0.01"/>
        <inertial pos="-1.0 0 0.05" mass="10" diaginertia="0.3 2.0 2.2"/>
        <geom name="trailer_tongue" type="capsule" fromto="0 0 0 -0.6 0 0" size="0.025" material="steel"/>
        <geom name="trailer_bed" type="box" pos="-1.2 0 0.06" size="0.55 0.3 0.05" material="trailer"/>
        <geom name="trailer_tail" type="box" pos="-1.725 0 0.06" size="0.025 0.3 0.08" material="trailer"/>
        <site name="trailer_hitch" pos="0 0 0" size="0.03"/>
        <site name="trailer_axle" pos="-1.5 0 -0.12" size="0.03"/>
        <site name="trailer_rear" pos="-1.75 0 -0.12" size="0.05" rgba="0.1 0.6 1 1"/>
        <body name="trailer_left_wheel" pos="-1.5 0.3 -0.12">
          <joint name="trailer_left_spin" class="spin"/>
          <geom name="trailer_left_tire" class="tire"/>
          <geom name="trailer_left_hub" class="wheel_visual"/>
        </body>
        <body name="trailer_right_wheel" pos="-1.5 -0.3 -0.12">
          <joint name="trailer_right_spin" class="spin"/>
          <geom name="trailer_right_tire" class="tire"/>
          <geom name="trailer_right_hub" class="wheel_visual"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude name="no_truck_trailer" body1="truck" body2="trailer"/>
    <exclude name="no_left_knuckle_truck" body1="truck" body2="front_left_knuckle"/>
    <exclude name="no_right_knuckle_truck" body1="truck" body2="front_right_knuckle"/>
    <exclude name="no_trailer_rear_left" body1="trailer" body2="rear_left_wheel"/>
    <exclude name="no_trailer_rear_right" body1="trailer" body2="rear_right_wheel"/>
    <exclude name="no_trailer_wheels_truck_left" body1="truck" body2="trailer_left_wheel"/>
    <exclude name="no_trailer_wheels_truck_right" body1="truck" body2="trailer_right_wheel"/>
  </contact>

  <actuator>
    <!-- Ackermann steering: each knuckle has its own servo; memetic_mj/physics computes the
         inner/outer angles from the bicycle-equivalent command. -->
    <position name="steer_left" joint="front_left_steer" kp="100" kv="2.6" ctrlrange="-0.7854 0.7854"/>
    <position name="steer_right" joint="front_right_steer" kp="100" kv="2.6" ctrlrange="-0.7854 0.7854"/>
    <!-- Driven rear wheels, each with its own speed target (an electronic differential). -->
    <velocity name="drive_left" joint="rear_left_spin" kv="60" forcerange="-40 40"/>
    <velocity name="drive_right" joint="rear_right_spin" kv="60" forcerange="-40 40"/>
  </actuator>
</mujoco>
