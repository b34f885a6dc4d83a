# Table II's protocol (stepostone.yaml) in StepOStone's gazebo-like domain: the robot's physics as the NavLoad
# gazebo-like suite (1 kHz explicit PD on torque motors with torque-speed limits, 20 ms action latency, elliptic
# cones at impratio 10 with the solver warmstart carried, condim-6 feet, floor friction 0.8) and a real depth
# camera: noise of std 0.01 m x (depth / 1 m)^2 and 2% of pixels missing (they read 0 m).
extends: stepostone.yaml
name: stepostone-gazebo-like
physics:
  name: gazebo-like
  sim: {timestep_s: 0.001, substeps: 20, cone: elliptic, impratio: 10.0, warmstart: carried, foot_condim: 6,
        iterations: 50, floor_friction: 0.8}
  explicit_pd: true
  action_latency_s: 0.02
  motor: {enabled: true, stall_torque_scale: 1.0}
  depth_noise_std_m: 0.01
  depth_missing_prob: 0.02
