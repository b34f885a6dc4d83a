# RLPD's spread over seeds in its target domain: the shipped experiment (base, collection and RLPD seed 0 are
# its cached jobs) plus RLPD seeds 1 and 2 on the same base and prior data, all evaluated on real-like
# (24 attempts) beside the zero-shot base.
extends: navload_rlpd.yaml
name: navload_rlpd_seeds
stages:
  - name: rlpd_planner_s1
    kind: train_planner
    controller: controller
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0,
           rewards: {near_goal: {weight: 1.0, params: {sigma_m: 0.2}}}}
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                bc_weight: 1.0}
    domain: real-like
    prior_data: collect
    budget: {num_envs: 1, env_steps: 1000, checkpoint_every: 250}
    seed: 1
  - name: rlpd_planner_s2
    kind: train_planner
    controller: controller
    task: {kind: navload, robot_frame_obs: true, episode_length_s: 20.0,
           rewards: {near_goal: {weight: 1.0, params: {sigma_m: 0.2}}}}
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                bc_weight: 1.0}
    domain: real-like
    prior_data: collect
    budget: {num_envs: 1, env_steps: 1000, checkpoint_every: 250}
    seed: 2
  - name: seeds
    kind: evaluate
    policies: [base_planner, rlpd_planner, rlpd_planner_s1, rlpd_planner_s2]
    domains: [real-like]
