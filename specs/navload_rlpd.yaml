# The paper's NavLoad experiment (Sec. V-B3, VI-A, Table I): frozen controller -> DroQ base planner
# in the training sim -> 10,000 base-policy transitions in the target domain -> RLPD (70:30 mix,
# 1,000 online steps) -> evaluation of both planners on the gazebo-like suite and the training sim.
extends: controller/go1_trot.yaml
name: navload_rlpd
description: HiLMa-Res NavLoad with DroQ then RLPD in the gazebo-like target domain
stages:
  - name: base_planner
    kind: train_planner
    controller: controller
    task: {kind: navload}
    algorithm: {kind: droq}
    # [choice] 12,000 steps at UTD 20 fit the 45-minute budget on 2 CPU cores (BENCHMARKS.md).
    budget: {num_envs: 1, env_steps: 12000, checkpoint_every: 1000}
  - name: collect
    kind: collect
    policy: base_planner
    domain: gazebo-like
    transitions: 10000
  - name: rlpd_planner
    kind: train_planner
    controller: controller
    task: {kind: navload}
    # RLPD starts from prior data, so it learns from its first online step (no random warm-up).
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1}
    domain: gazebo-like
    prior_data: collect
    budget: {num_envs: 1, env_steps: 1000, checkpoint_every: 250}
  - name: evaluate
    kind: evaluate
    policies: [base_planner, rlpd_planner]
    domains: [train, gazebo-like]
