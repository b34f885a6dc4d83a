# Dribble command tracking in Dribble's gazebo-like domain: the robot's physics as the NavLoad gazebo-like suite
# (1 kHz explicit PD on torque motors with torque-speed limits, 20 ms action latency, elliptic cones at impratio 10
# with the solver warmstart carried, condim-6 feet, floor friction 0.8) and the ball's own differences: DribbleBot's
# ball.urdf radius (0.1 m, training 0.0889), its nominal mass unscaled (0.318 kg, training 0.16-0.25), rolling
# resistance (training: none), drag at the top of the training range, a noisy detection. The protocol of
# dribble-tracking.
extends: dribble-tracking.yaml
name: dribble-tracking-gazebo-like
physics:
  name: gazebo-like
  sim: {timestep_s: 0.001, substeps: 20, cone: elliptic, impratio: 10.0, warmstart: carried, foot_condim: 6,
        iterations: 50, floor_friction: 0.8}
  explicit_pd: true
  action_latency_s: 0.02
  motor: {enabled: true, stall_torque_scale: 1.0}
  ball_radius_m: 0.1
  ball_mass_kg: 0.318
  ball_rolling_friction_m: 0.002
  ball_drag_coefficient: 0.8
  ball_position_noise_m: 0.02
