# The gazebo-like physics and sensing with goals all around the load: 8 directions (every 45 deg) at 0.8,
# 1.0 and 1.2 m from the load, one attempt each (24), so a table is not four directions deep.
extends: gazebo-like.yaml
name: gazebo-like-wide
attempts_per_goal: 1
goals_relative_to_load_m:
  - [0.8, 0.0]
  - [1.0, 0.0]
  - [1.2, 0.0]
  - [0.5657, 0.5657]
  - [0.7071, 0.7071]
  - [0.8485, 0.8485]
  - [0.0, 0.8]
  - [0.0, 1.0]
  - [0.0, 1.2]
  - [-0.5657, 0.5657]
  - [-0.7071, 0.7071]
  - [-0.8485, 0.8485]
  - [-0.8, 0.0]
  - [-1.0, 0.0]
  - [-1.2, 0.0]
  - [-0.5657, -0.5657]
  - [-0.7071, -0.7071]
  - [-0.8485, -0.8485]
  - [-0.0, -0.8]
  - [-0.0, -1.0]
  - [-0.0, -1.2]
  - [0.5657, -0.5657]
  - [0.7071, -0.7071]
  - [0.8485, -0.8485]
