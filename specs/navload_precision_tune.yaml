# Choosing how the base planner is trained to leave the load at the goal (issue 16's bars: at rest within
# 0.3 m), on suites that are never reported: the training sim with gazebo-like-tune's protocol, and
# gazebo-like-tune itself (goal directions the reported suites do not use, its own noise seed). What is chosen
# here goes into specs/navload_rlpd.yaml's base_planner and is reported there (gazebo-like-24, gazebo-like-wide,
# real-like).
#   hilma run specs/navload_precision_tune.yaml --only tune
# Each variant is the shipped base planner's stage (the same budget, randomization and DroQ settings) with
# another task:
#   base_rest            training episodes end as attempts end (end_at_rest), a bonus where the load is left
#                        (rest_at_goal, 10 = a metre of move_load at the centre, ~0 at the 0.6 m rim)
#   base_rest_potential  the same with close_load replaced by approach_load (its potential difference): with
#                        close_load paid every step, ending an episode forgoes its stream, which may teach the
#                        planner never to leave the load at rest
#   base_rest_potential_latency  the same with 0-20 ms of action latency in training (the gazebo-like suites have
#                        20 ms): base_rest_potential learnt the training sim within ~8,000 steps, so the slower learning
#                        that latency cost the base on 2026-12-13 may now fit the budget
extends: navload_rlpd.yaml
name: navload_precision_tune
description: Base planner variants trained to leave the load at the goal, chosen on the tuning suites
stages:
  - name: base_rest
    kind: train_planner
    controller: controller
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
           rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}}}
    randomization: &base_randomization
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: &base_algorithm {kind: droq, init_temperature: 0.01, warmup_steps: 100, buffer_size: 500000}
    budget: &base_budget {num_envs: 32, env_steps: 14000, checkpoint_every: 1000}
  - name: base_rest_potential
    kind: train_planner
    controller: controller
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
           rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                     approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    randomization: *base_randomization
    algorithm: *base_algorithm
    budget: *base_budget
  - name: base_rest_potential_latency
    kind: train_planner
    controller: controller
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
           rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                     approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.02]}
    algorithm: *base_algorithm
    budget: *base_budget
  - name: tune
    kind: evaluate
    policies: [base_rest, base_rest_potential, base_rest_potential_latency]
    domains: [train, gazebo-like-tune]
    train_protocol: gazebo-like-tune
