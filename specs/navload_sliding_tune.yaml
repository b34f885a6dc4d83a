# Choosing whether the base planner should meet sliding loads in training (issue 16: in real-like the load slides
# on at friction 0.35 after a push, and the shipped base, trained where a load stops when not pushed, leaves it at
# rest within 0.3 m in a third of the attempts). On suites that are never reported: the training sim with
# gazebo-like-tune's protocol, gazebo-like-tune and real-like-tune (real-like's physics and sensing, other goals
# and noise). What is chosen here goes into specs/navload_rlpd.yaml's base_planner and is reported there.
#   hilma run specs/navload_sliding_tune.yaml --only tune
# The variant is the shipped base planner's stage (the same budget, randomization and DroQ settings) with:
#   base_sliding  the load-floor friction drawn per episode from 0.3-1.0 (load_floor_friction) and the load's last
#                 two sightings observed (load_history_steps: 2), so a planner can tell a load still sliding
# The shipped base (base_planner, cached) is evaluated beside it.
extends: navload_rlpd.yaml
name: navload_sliding_tune
description: A base planner trained with sliding loads, against the shipped base, on the tuning suites
stages:
  - name: base_sliding
    kind: train_planner
    controller: controller
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
           load_floor_friction: [0.3, 1.0], load_history_steps: 2,
           rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                     approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.02]}
    algorithm: {kind: droq, init_temperature: 0.01, warmup_steps: 100, buffer_size: 500000}
    budget: {num_envs: 32, env_steps: 14000, checkpoint_every: 1000}
  - name: tune
    kind: evaluate
    policies: [base_planner, base_sliding]
    domains: [train, gazebo-like-tune, real-like-tune]
    train_protocol: gazebo-like-tune
