# Choosing how the base planner is trained to leave the load at the goal (the precision bars: at rest within
# 0.3 m), on suites that are never reported: the training sim with gazebo-like-tune's protocol, and
# gazebo-like-tune itself (goal directions the reported suites do not use, its own noise seed). What is chosen
# here goes into specs/navload_rlpd.yaml and is reported there on gazebo-like-24, gazebo-like-wide and real-like.
#   hilma run specs/navload_precision_tune.yaml --only tune
# The grid: training episodes that end as attempts end (end_at_rest), with the rest_at_goal term off or on.
extends: navload_rlpd.yaml
name: navload_precision_tune
description: Base planner trained to leave the load at the goal, chosen on the tuning suites
stages:
  - name: base_planner
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
           rewards: {rest_at_goal: {weight: 5.0, params: {sigma_m: 0.2}}}}
  - name: tune
    kind: evaluate
    policies: [base_planner]
    domains: [train, gazebo-like-tune]
    train_protocol: gazebo-like-tune
sweep:
  stages.base_planner.task.rewards.rest_at_goal.weight: [0.0, 5.0]
