# Fig. 5's U-turn (dribble-uturn's protocol) in Dribble's gazebo-like domain (dribble-tracking-gazebo-like.yaml
# says what differs from training).
extends: dribble-uturn.yaml
name: dribble-uturn-gazebo-like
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
