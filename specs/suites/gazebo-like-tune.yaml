# A suite for choosing settings, never for reporting them: the gazebo-like physics and sensing with goals at
# directions none of the reported suites use (22.5 deg off gazebo-like-wide's 8, at 0.9 and 1.1 m), one
# attempt each (16), and its own noise seed. Settings chosen on it are then reported on gazebo-like-24,
# gazebo-like-wide and real-like.
extends: gazebo-like.yaml
name: gazebo-like-tune
attempts_per_goal: 1
seed: 7001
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
