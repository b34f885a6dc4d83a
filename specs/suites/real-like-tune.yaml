# A suite for choosing RLPD's settings, never for reporting them: the real-like physics and sensing (its load,
# floor and noise) with gazebo-like-tune's goals (directions none of the reported suites use, at 0.9 and
# 1.1 m), one attempt each (16), and its own noise seed. Settings chosen on it are reported on real-like.
extends: real-like.yaml
name: real-like-tune
attempts_per_goal: 1
seed: 7004
goals_relative_to_load_m:
  - [0.8315, 0.3444]
  - [1.0163, 0.4210]
  - [0.3444, 0.8315]
  - [0.4210, 1.0163]
  - [-0.3444, 0.8315]
  - [-0.4210, 1.0163]
  - [-0.8315, 0.3444]
  - [-1.0163, 0.4210]
  - [-0.8315, -0.3444]
  - [-1.0163, -0.4210]
  - [-0.3444, -0.8315]
  - [-0.4210, -1.0163]
  - [0.3444, -0.8315]
  - [0.4210, -1.0163]
  - [0.8315, -0.3444]
  - [1.0163, -0.4210]
