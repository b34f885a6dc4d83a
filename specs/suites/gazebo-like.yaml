# The sim-to-sim target domain (paper Table I protocol). Differs from training in the ways that
# matter: 1 kHz physics with PD at that rate, elliptic cones and condim-6 feet, other frictions,
# a bevelled (not cubic) heavier load, UWB-like load position noise, action latency, motor
# torque-speed limits. Also the RLPD target domain.
kind: navload
name: gazebo-like
sim:
  timestep_s: 0.001
  substeps: 20
  cone: elliptic
  # [choice] impratio 10 (training: 1): elliptic cones with stiffer friction than training's. Stepped as plain
  # MuJoCo steps (the solver warmstart carried from physics step to physics step), a dropped spinning load
  # comes to rest at impratio 1-10 and not at 30 within 4 s; 10 is the stiffest measured value that settles
  # (tests/test_navload.py; BENCHMARKS.md, "The gazebo-like load never came to rest").
  impratio: 10.0
  warmstart: carried
  foot_condim: 6
  iterations: 50
  floor_friction: 0.8
load_size_m: [0.28, 0.22, 0.17]
load_mass_kg: 2.0
load_friction: 0.65
load_chamfer: true
position_noise: {far_std_m: 0.02, near_std_m: 0.08, near_radius_m: 0.6}
explicit_pd: true
action_latency_s: 0.02
motor: {enabled: true, stall_torque_scale: 1.0}
goals_relative_to_load_m: [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
attempts_per_goal: 2
robot_start_behind_load_m: 1.0
timeout_s: 60.0
success_radius_m: 0.6
seed: 2024
