# The paper's NavLoad experiment (Sec. V-B3, VI-A, Table I): frozen controller -> DroQ base planner
# in the training sim -> 10,000 base-policy transitions in the target domain (real-like) -> RLPD (70:30 mix,
# 1,000 online steps) -> evaluation of both planners: sim-to-sim zero-shot on the gazebo-like suites (Table I's 8
# attempts, 24 attempts, 8 goal directions) and the training sim; the target domain real-like.
extends: controller/go1_trot.yaml
name: navload_rlpd
description: HiLMa-Res NavLoad with DroQ, then RLPD in the real-like target domain
stages:
  - name: base_planner
    kind: train_planner
    controller: controller
    # [choice] robot_frame_obs: the paper's global-frame positions plus load - robot and goal - load in the
    # robot's heading frame (the frame of the CPG commands); see NavLoadTask.robot_frame_obs.
    # [choice] episode_length_s 20 (task default 30): a push takes 2-25 s, and shorter episodes give the
    # same budget more starts (5,704 episodes instead of 3,904). Measured at this budget: 100% vs 75% in the
    # training sim, 58% vs 43% of training episodes ending in the goal (BENCHMARKS.md, "NavLoad trials").
    # [choice] end_at_rest, rest_at_goal 10 (sigma 0.2 m) and approach_load 5 in place of close_load: training
    # episodes end as attempts end (the load at rest after entering the 0.6 m disc), a bonus where the load is left,
    # and the pull toward the load as a potential difference, so that ending an episode forgoes nothing. With
    # close_load paid every step the planner learnt never to push; with approach_load it left the load within
    # 0.15 m of the goal in every training-sim attempt (BENCHMARKS.md, "Training the base planner to leave the load
    # at the goal"; chosen on the tuning suites only).
    task: &base_task
      {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
       rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                 approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    # [choice] Action latency of 0-20 ms per episode in the training sim, nothing else randomised (gazebo-like
    # has 20 ms). With 0-10 ms this base fell in 4 of 16 gazebo-like-tune attempts; with 0-20 ms in none, and it
    # still learnt the training sim within the budget (BENCHMARKS.md, "Training the base planner to leave the load
    # at the goal"; with the earlier reward 0-20 ms learnt too slowly: "Training-sim randomization for the base
    # planner").
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.02]}
    # [choice] init_temperature 0.01 (WITP: 0.1): NavLoad's rewards are ~0.1-0.5 per planner step, and at
    # 0.1 the entropy bonus made up ~90% of Q for the first 6,000 updates (the policy stayed random;
    # BENCHMARKS.md, "How the NavLoad budget was chosen").
    algorithm: {kind: droq, init_temperature: 0.01, warmup_steps: 100, buffer_size: 500000}
    # [choice] 32 envs x 14,000 steps (448,000 transitions, UTD 20 per step = 0.6 per transition): the
    # budget that fits ~26 of the 45 minutes on 2 CPU cores with the env pipelined beside the learner (~33 on the
    # 2026-12-23 machine).
    # The sim is cheap next to the learner, so breadth of data beats the per-transition UTD here
    # (BENCHMARKS.md, "How the NavLoad budget was chosen").
    budget: {num_envs: 32, env_steps: 14000, checkpoint_every: 1000}
  - name: collect
    kind: collect
    policy: base_planner
    # RLPD's target domain: real-like stands for the paper's real robot (Table I's sim-to-sim rows are zero-shot).
    domain: real-like
    transitions: 10000
  - name: rlpd_planner
    kind: train_planner
    controller: controller
    # The base's task, so its reward is the prior data's; its episodes end as the base's do (the load at rest after
    # entering the disc, rest_at_goal paying where it was left), not at the disc's rim.
    task: *base_task
    # RLPD starts from prior data, so it learns from its first online step (no random warm-up).
    # [choice] bc_weight 1.0 (TD3+BC's form; its alpha 2.5 is 0.4): a behaviour-cloning term keeps the new
    # policy near the actions its critic has seen (without it they ended 0.3-0.9 of the [-1, 1] range from
    # the prior data's; BENCHMARKS.md, "RLPD behaviour cloning and attempts that end at the goal"). On the
    # gazebo-like suite, seed 0, 8 / 24 attempts: 0.4 -> 75% / 79.2%, 1.0 -> 100% / 100%, 2.5 -> 100% /
    # 95.8%, against the base's 87.5% / 91.7%; seeds 1 and 2 in BENCHMARKS.md, "RLPD on the fixed gazebo-like
    # suite".
    algorithm: {kind: rlpd, offline_ratio: 0.7, online_steps: 1000, warmup_steps: 1, init_temperature: 0.01,
                bc_weight: 1.0}
    domain: real-like
    prior_data: collect
    # [choice] init_actor: the base's actor, where the paper's RLPD starts from scratch. On real-like-tune (seed
    # 10, 16 attempts) a fresh actor left the load at rest within 0.3 m in 2/16 against the base's 8/16; started
    # from the base in 9/16, with 2 falls against the base's 4 (specs/navload_rlpd_tune.yaml; BENCHMARKS.md,
    # "What RLPD starts from").
    init_actor: base_planner
    budget: {num_envs: 1, env_steps: 1000, checkpoint_every: 250}
  - name: evaluate
    kind: evaluate
    policies: [base_planner, rlpd_planner]
    # Sim-to-sim (every method zero-shot, Table I): gazebo-like (its 8 attempts), gazebo-like-24 (the same
    # physics, 24 attempts, a tighter estimate), gazebo-like-wide (goals in 8 directions). Target domain:
    # real-like, where rlpd_planner was trained (the paper's real-world rows), with the base zero-shot beside it.
    domains: [train, gazebo-like, gazebo-like-24, gazebo-like-wide, real-like]
    # RLPD is a target-domain method (the paper's real-world rows): evaluated where it trained, as Table I does.
    policy_domains: {rlpd_planner: [real-like]}
