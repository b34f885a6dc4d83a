# Choosing what RLPD starts from in its target domain (issue 16: RLPD above the zero-shot base at 0.3 m on
# real-like), on what is never reported: RLPD seed 10 (the reported seeds are 0-2) and the real-like-tune suite.
# The base planner and its 10,000 real-like transitions are the shipped experiment's (cached). What is chosen
# goes into specs/navload_rlpd.yaml's rlpd_planner and is reported there and in specs/navload_rlpd_seeds.yaml.
#   hilma run specs/navload_rlpd_tune.yaml --only tune
# Variants (each the shipped rlpd_planner stage, seed 10, with):
#   rlpd_fresh        nothing else: a fresh actor, as the paper's RLPD and the shipped stage
#   rlpd_init         init_actor: base_planner (the actor that collected the prior data)
#   rlpd_init_prior   the same, with 1,000 updates on the prior data before the first online step, so the
#                     fresh critic has seen the base's data before the actor follows it online
#   rlpd_init_nobc    init_actor, bc_weight 0: the paper's RLPD loss from the base's actor
# Second round, around rlpd_init_prior (the first round's best with rlpd_init; BENCHMARKS.md, "What RLPD starts
# from"), with a second tuning seed (11):
#   rlpd_init_prior_s11       rlpd_init_prior, seed 11
#   rlpd_init_prior_bc04[_s11]  bc_weight 0.4 (TD3+BC's alpha 2.5): the actor freer to follow the critic
#   rlpd_init_prior_bc25      bc_weight 2.5: closer to the base's actions
# Third round, RLPD's own critic (ikostrikov/rlpd's configs, where the shipped stage keeps DroQ's): 10 Q heads with
# the target's min over a random 2 of them, no critic dropout, on both tuning seeds, beside rlpd_init on seed 11:
#   rlpd_init_s11             rlpd_init, seed 11
#   rlpd_init_ens10[_s11]     rlpd_init with num_qs 10, num_min_qs 2, critic_dropout 0
# Fourth round, after real-like's load-floor friction was made to act (load_floor_friction; before, MuJoCo's
# larger-of-the-pair rule gave the load the floor's 0.8): the base, a fresh actor and init_actor on both seeds again.
# Rounds 1-3 ran on the earlier real-like: their figures in BENCHMARKS.md are not what this file now reruns.
# Fifth round, on what RLPD sees of the load at rest: rlpd_init with its online episodes as long as an evaluation
# attempt (60 s, from the base's 20 s), so that more of them run until the sliding load comes to rest and
# rest_at_goal pays, on both tuning seeds (hilma run specs/navload_rlpd_tune.yaml --only tune5):
#   rlpd_long[_s11]   rlpd_init with task.episode_length_s 60; not adopted (BENCHMARKS.md, "RLPD with online
#                     episodes as long as an attempt")
extends: navload_rlpd.yaml
name: navload_rlpd_tune
description: What RLPD starts from in the real-like target domain, chosen on an unreported seed and suite
stages:
  - name: rlpd_fresh
    kind: train_planner
    controller: controller
    seed: 10
    task: &base_task
      {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
       rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                 approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    algorithm: &rlpd {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                      bc_weight: 1.0}
    domain: real-like
    prior_data: collect
    budget: &rlpd_budget {num_envs: 1, env_steps: 1000, checkpoint_every: 250}
  - name: rlpd_init
    kind: train_planner
    controller: controller
    seed: 10
    task: *base_task
    algorithm: *rlpd
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_prior
    kind: train_planner
    controller: controller
    seed: 10
    task: *base_task
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                bc_weight: 1.0, prior_updates: 1000}
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_nobc
    kind: train_planner
    controller: controller
    seed: 10
    task: *base_task
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01}
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_prior_s11
    kind: train_planner
    controller: controller
    seed: 11
    task: *base_task
    algorithm: &rlpd_prior {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1,
                            init_temperature: 0.01, bc_weight: 1.0, prior_updates: 1000}
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_prior_bc04
    kind: train_planner
    controller: controller
    seed: 10
    task: *base_task
    algorithm: &rlpd_prior_bc04 {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1,
                                 init_temperature: 0.01, bc_weight: 0.4, prior_updates: 1000}
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_prior_bc04_s11
    kind: train_planner
    controller: controller
    seed: 11
    task: *base_task
    algorithm: *rlpd_prior_bc04
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_prior_bc25
    kind: train_planner
    controller: controller
    seed: 10
    task: *base_task
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                bc_weight: 2.5, prior_updates: 1000}
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_s11
    kind: train_planner
    controller: controller
    seed: 11
    task: *base_task
    algorithm: *rlpd
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_ens10
    kind: train_planner
    controller: controller
    seed: 10
    task: *base_task
    algorithm: &rlpd_ens10 {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                            bc_weight: 1.0, num_qs: 10, num_min_qs: 2, critic_dropout: 0.0}
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_init_ens10_s11
    kind: train_planner
    controller: controller
    seed: 11
    task: *base_task
    algorithm: *rlpd_ens10
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: tune
    kind: evaluate
    policies: [base_planner, rlpd_fresh, rlpd_init, rlpd_init_prior, rlpd_init_nobc]
    domains: [real-like-tune]
  - name: tune2
    kind: evaluate
    policies: [rlpd_init_prior_s11, rlpd_init_prior_bc04, rlpd_init_prior_bc04_s11, rlpd_init_prior_bc25]
    domains: [real-like-tune]
  - name: tune3
    kind: evaluate
    policies: [rlpd_init_s11, rlpd_init_ens10, rlpd_init_ens10_s11]
    domains: [real-like-tune]
  - name: tune4
    kind: evaluate
    policies: [base_planner, rlpd_fresh, rlpd_init, rlpd_init_s11]
    domains: [real-like-tune]
  - name: rlpd_long
    kind: train_planner
    controller: controller
    seed: 10
    task: &long_task
      {kind: navload, robot_frame_obs: true, episode_length_s: 60.0, end_at_rest: true,
       rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                 approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    algorithm: *rlpd
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: rlpd_long_s11
    kind: train_planner
    controller: controller
    seed: 11
    task: *long_task
    algorithm: *rlpd
    domain: real-like
    prior_data: collect
    init_actor: base_planner
    budget: *rlpd_budget
  - name: tune5
    kind: evaluate
    policies: [rlpd_long, rlpd_long_s11]
    domains: [real-like-tune]
