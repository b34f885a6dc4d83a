<!-- Unitree Go1 for hilma: primitive collision geometry, masses/inertias from the unitree_ros Go1 URDF (see README.md). BSD-3-Clause. -->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="go1">
      <joint type="hinge" armature="0.01" damping="0.5" frictionloss="0.2"/>
      <!-- robot collision geoms: group 1, contype 1 / conaffinity 0 = they touch the world and objects, never each other -->
      <geom group="1" contype="1" conaffinity="0" friction="0.8 0.02 0.01" rgba="0.25 0.25 0.28 1"/>
      <site group="4" rgba="1 0 0 1"/>
      <default class="hip">
        <joint axis="1 0 0" range="-0.863 0.863"/>
      </default>
      <default class="thigh">
        <joint axis="0 1 0" range="-0.686 4.501"/>
        <geom type="capsule" size="0.02" fromto="0 0 -0.02 0 0 -0.19"/>
      </default>
      <default class="calf">
        <joint axis="0 1 0" range="-2.818 -0.888"/>
        <geom type="capsule" size="0.012" fromto="0 0 -0.02 0 0 -0.19"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.02" pos="0 0 -0.213" rgba="0.1 0.1 0.1 1"/>
        <!-- site radius > foot radius so a touch sensor on it sees the foot contacts -->
        <site type="sphere" size="0.025" pos="0 0 -0.213"/>
      </default>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0" rgba="0.35 0.35 0.4 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.30" childclass="go1">
      <freejoint name="root"/>
      <inertial pos="0.0223 0.002 -0.0005" mass="5.204" fullinertia="0.016813 0.063010 0.071655 -2.2968e-4 -2.9453e-4 -4.187e-5"/>
      <geom name="trunk_geom" type="box" size="0.1881 0.04675 0.057" rgba="0.8 0.45 0.1 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
    <body name="FL_hip" pos="0.1881 0.04675 0">
      <inertial pos="-0.0049166 0.00286407 -8.865e-05" mass="0.68" fullinertia="0.000943292 0.000621576 0.00101237 -3.88359e-05 -4.46329e-08 -7.0024e-07"/>
      <joint name="FL_hip_joint" class="hip"/>
      <geom name="FL_hip_geom" class="visual" type="cylinder" size="0.046 0.02" pos="0 0.045 0" zaxis="0 1 0"/>
      <body name="FL_thigh" pos="0 0.08 0">
        <inertial pos="-0.00304722 -0.0164615 -0.0305004" mass="1.009" fullinertia="0.00454925 0.00457771 0.000767357 -4.89628e-06 -9.07198e-06 -4.90083e-05"/>
        <joint name="FL_thigh_joint" class="thigh"/>
        <geom name="FL_thigh_geom" class="thigh"/>
        <body name="FL_calf" pos="0 0 -0.213">
          <inertial pos="0.00429862 0.000976676 -0.146197" mass="0.195862" fullinertia="0.00148469 0.00149721 3.60808e-05 -3.63148e-07 -2.48387e-05 -5.64353e-06"/>
          <joint name="FL_calf_joint" class="calf"/>
          <geom name="FL_calf_geom" class="calf"/>
          <geom name="FL_foot_geom" class="foot"/>
          <site name="FL_foot" class="foot"/>
        </body>
      </body>
    </body>
    <body name="FR_hip" pos="0.1881 -0.04675 0">
      <inertial pos="-0.0049166 -0.00286407 -8.865e-05" mass="0.68" fullinertia="0.000943292 0.000621576 0.00101237 3.88359e-05 -4.46329e-08 7.0024e-07"/>
      <joint name="FR_hip_joint" class="hip"/>
      <geom name="FR_hip_geom" class="visual" type="cylinder" size="0.046 0.02" pos="0 -0.045 0" zaxis="0 1 0"/>
      <body name="FR_thigh" pos="0 -0.08 0">
        <inertial pos="-0.00304722 0.0164615 -0.0305004" mass="1.009" fullinertia="0.00454925 0.00457771 0.000767357 4.89628e-06 -9.07198e-06 4.90083e-05"/>
        <joint name="FR_thigh_joint" class="thigh"/>
        <geom name="FR_thigh_geom" class="thigh"/>
        <body name="FR_calf" pos="0 0 -0.213">
          <inertial pos="0.00429862 -0.000976676 -0.146197" mass="0.195862" fullinertia="0.00148469 0.00149721 3.60808e-05 3.63148e-07 -2.48387e-05 5.64353e-06"/>
          <joint name="FR_calf_joint" class="calf"/>
          <geom name="FR_calf_geom" class="calf"/>
          <geom name="FR_foot_geom" class="foot"/>
          <site name="FR_foot" class="foot"/>
        </body>
      </body>
    </body>
    <body name="RL_hip" pos="-0.1881 0.04675 0">
      <inertial pos="0.0049166 0.00286407 -8.865e-05" mass="0.68" fullinertia="0.000943292 0.000621576 0.00101237 3.88359e-05 4.46329e-08 -7.0024e-07"/>
      <joint name="RL_hip_joint" class="hip"/>
      <geom name="RL_hip_geom" class="visual" type="cylinder" size="0.046 0.02" pos="0 0.045 0" zaxis="0 1 0"/>
      <body name="RL_thigh" pos="0 0.08 0">
        <inertial pos="-0.00304722 -0.0164615 -0.0305004" mass="1.009" fullinertia="0.00454925 0.00457771 0.000767357 -4.89628e-06 -9.07198e-06 -4.90083e-05"/>
        <joint name="RL_thigh_joint" class="thigh"/>
        <geom name="RL_thigh_geom" class="thigh"/>
        <body name="RL_calf" pos="0 0 -0.213">
          <inertial pos="0.00429862 0.000976676 -0.146197" mass="0.195862" fullinertia="0.00148469 0.00149721 3.60808e-05 -3.63148e-07 -2.48387e-05 -5.64353e-06"/>
          <joint name="RL_calf_joint" class="calf"/>
          <geom name="RL_calf_geom" class="calf"/>
          <geom name="RL_foot_geom" class="foot"/>
          <site name="RL_foot" class="foot"/>
        </body>
      </body>
    </body>
    <body name="RR_hip" pos="-0.1881 -0.04675 0">
      <inertial pos="0.0049166 -0.00286407 -8.865e-05" mass="0.68" fullinertia="0.000943292 0.000621576 0.00101237 -3.88359e-05 4.46329e-08 7.0024e-07"/>
      <joint name="RR_hip_joint" class="hip"/>
      <geom name="RR_hip_geom" class="visual" type="cylinder" size="0.046 0.02" pos="0 -0.045 0" zaxis="0 1 0"/>
      <body name="RR_thigh" pos="0 -0.08 0">
        <inertial pos="-0.00304722 0.0164615 -0.0305004" mass="1.009" fullinertia="0.00454925 0.00457771 0.000767357 4.89628e-06 -9.07198e-06 4.90083e-05"/>
        <joint name="RR_thigh_joint" class="thigh"/>
        <geom name="RR_thigh_geom" class="thigh"/>
        <body name="RR_calf" pos="0 0 -0.213">
          <inertial pos="0.00429862 -0.000976676 -0.146197" mass="0.195862" fullinertia="0.00148469 0.00149721 3.60808e-05 3.63148e-07 -2.48387e-05 5.64353e-06"/>
          <joint name="RR_calf_joint" class="calf"/>
          <geom name="RR_calf_geom" class="calf"/>
          <geom name="RR_foot_geom" class="foot"/>
          <site name="RR_foot" class="foot"/>
        </body>
      </body>
    </body>
    </body>
  </worldbody>
</mujoco>
