# Table I (paper Sec. VI-A1): HiLMa-Res against the three end-to-end baselines on NavLoad, every method trained
# in the training sim and evaluated zero-shot on the gazebo-like suite. The HiLMa-Res jobs are navload_rlpd's
# (same specs, so the same hashes: cached, or pretrained); this file adds the baselines and their table.
#
# Each baseline is ONE rsl-rl PPO policy on the Go1's 12 joint targets at 50 Hz (no controller, no planner), in
# the controller's training sim with the controller stage's dynamics randomization (the BaselineStage default
# equals go1_trot's), NavLoad's load, goal, episodes and observations (hilma.envs.baseline_navload):
#   reward_shaping  legged_gym's reward set (A1 scales) + NavLoad's task reward
#   amp             AMP_for_hardware's discriminator and style reward over CPG + IK trot clips (motion_dataset),
#                   mixed with the task reward (lerp 0.3)
#   motion_tracking the controller's toe tracking of the nominal CPG (no Bezier residual; CPG command from the
#                   heuristic toward the load) + base penalties + NavLoad's task reward
# The heuristic command, the task-reward rate scaling and the other choices are the [choice] descriptions in
# hilma/spec/algorithm.py and hilma/envs/baseline_terms.py.
extends: navload_rlpd.yaml
name: table1
description: Table I - HiLMa-Res vs Reward Shaping, AMP and Motion Tracking on NavLoad (sim-to-sim)
stages:
  - name: motion_dataset
    kind: motion_dataset
    # 400 clips x 2 s at 50 Hz: 40,000 expert transitions, commands uniform over the gait's ranges.
    clips: 400
    clip_s: 2.0
  # Budgets: at least what HiLMa-Res spent, in samples (controller 256 x 24 x 5,000 = 30.7M + base planner 448k
  # transitions = 31.2M) and in wall time on this machine (controller 4,718 s + base planner 1,489 s = 6,207 s).
  # Reward Shaping and Motion Tracking: 256 envs x 24 steps x 10,000 iterations = 61.4M samples, about twice
  # HiLMa-Res's, and at the rate of the machine the budget was sized on more than its wall time. AMP's discriminator
  # makes each iteration several times slower, so AMP gets HiLMa-Res's samples: 5,100 iterations (31.3M). The
  # rates are in BENCHMARKS.md.
  # The task is the base planner's (navload_rlpd.yaml: 20 s episodes that end with the load at rest, rest_at_goal,
  # approach_load), so every method is rewarded for the same thing (tests/test_baselines.py checks it).
  - name: reward_shaping
    kind: train_baseline
    task: &base_task
      {kind: navload, robot_frame_obs: true, episode_length_s: 20.0, end_at_rest: true,
       rewards: {rest_at_goal: {weight: 10.0, params: {sigma_m: 0.2}}, close_load: {weight: 0.0},
                 approach_load: {weight: 5.0, params: {sigma_per_m: 1.0}}}}
    algorithm: {kind: reward_shaping}
    budget: {num_envs: 256, iterations: 10000, checkpoint_every: 50}
  - name: amp
    kind: train_baseline
    task: *base_task
    algorithm: {kind: amp}
    motion_dataset: motion_dataset
    budget: {num_envs: 256, iterations: 5100, checkpoint_every: 50}
  # [choice] update_threads 2 for Motion Tracking and AMP (AMP's default): the env is idle during the update, which
  # two threads then speed up (BENCHMARKS.md, "Baseline updates on two torch threads"). Reward Shaping keeps the
  # runner's one thread: its training was under way when this was measured.
  - name: motion_tracking
    kind: train_baseline
    task: *base_task
    algorithm: {kind: motion_tracking, command_source: toward_load, update_threads: 2}
    budget: {num_envs: 256, iterations: 10000, checkpoint_every: 50}
  - name: table1
    kind: evaluate
    policies: [base_planner, reward_shaping, amp, motion_tracking, rlpd_planner]
    # Sim-to-sim rows, every method zero-shot: Table I's 8 attempts (gazebo-like), the same physics with 24
    # attempts, and the training sim with gazebo-like-24's protocol (24 attempts, 6 per goal direction): the
    # training-sim success every method must reach (the paper trains each "until it converges and achieves
    # comparable success rates"). Target-domain rows (the paper's real-world ones): real-like, where RLPD trained,
    # with the base zero-shot beside it.
    domains: [train, gazebo-like, gazebo-like-24, real-like]
    policy_domains:
      reward_shaping: [train, gazebo-like, gazebo-like-24]
      amp: [train, gazebo-like, gazebo-like-24]
      motion_tracking: [train, gazebo-like, gazebo-like-24]
      rlpd_planner: [real-like]
    train_protocol: gazebo-like-24
    layout: table1
