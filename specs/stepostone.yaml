# The paper's StepOStone task (Sec. V-A4, V-B, VI-C; Table II): the frozen controller (pretrained:go1_trot's job)
# -> a PPO planner (rsl-rl-lib) with the paper's recurrent vision network (depth 43 x 29 -> conv 5x5 x32, max-pool
# 2, conv 3x3 x64, linear 64, GRU 64, concatenated with the state, MLP [64, 32] ELU) walking a course of stones
# straight ahead without touching them -> the same planner without depth (state only, an MLP [64, 32]: the
# ablation row) -> Table II on the training sim and on StepOStone's gazebo-like domain.
extends: controller/go1_trot.yaml
name: stepostone
description: HiLMa-Res StepOStone with PPO over the frozen controller, depth + GRU, and its state-only ablation
stages:
  - name: stepostone_planner
    kind: train_planner
    controller: controller
    # StepOStoneTask's defaults (hilma/spec/tasks/stepostone.py): 24 blocks 0.03-0.05 m wide, 0.05-0.10 m tall,
    # 0.05-0.10 m long across the course, 0.22-0.32 m apart from 0.6 m ahead, +-0.2 m off the line, turned +-15 deg;
    # 0.4 m/s commanded; 20 s episodes; the reward 0.7 no_leg_contact + 0.3 no_stepping + 1.0 progress; the course
    # steered by its line (course_steering: the planner sets the swing feet); a stone hit is knocked down.
    task: {kind: stepostone}
    # The planner acts once per swing phase (planner_interval: swing_phase). The state: attitude, angular
    # velocity, phase, the command, the offset across the course, the base's planar velocity; the depth camera
    # (DepthCameraSpec's defaults: the Go1's head, 40 deg down, 87 x 58 deg) is the "depth" group. The critic is
    # an MLP on the state and the privileged next 3 stones and base height (StepOStoneTask.critic_blocks).
    observation: {history_steps: 0, privileged_critic: true, depth: {}}
    # [choice] As the Dribble planner's: 0-10 ms action latency per episode in the training sim, nothing else.
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    # The paper's head MLP [64, 32] ELU after the GRU (hilma/learn/depth_gru.py); [choice] gamma 0.95 per planner
    # step (~0.25 s): a 5 s horizon, ~2 m of course at 0.4 m/s.
    algorithm: {kind: ppo, gamma: 0.95, actor_hidden: [64, 32], critic_hidden: [128, 64, 32]}
    # [choice] 128 envs x 24 planner steps x 200 iterations = 614k planner steps (~7,500 episodes of 20 s), ~21 s
    # an iteration on the 2-core machine (~1.2 h). Chosen on stepostone-tune (never reported) over 400 iterations,
    # for both planners (BENCHMARKS.md, "StepOStone planners"). A longer budget continues this job's last
    # checkpoint, as a controller's does.
    budget: {num_envs: 128, iterations: 200, checkpoint_every: 50}
  - name: stepostone_state_only
    # The ablation row: the same planner without the depth camera (state only, an MLP [64, 32]) on the same budget;
    # the env alone runs ~3x faster without the images and the update has no CNN.
    kind: train_planner
    controller: controller
    task: {kind: stepostone}
    observation: {history_steps: 0, privileged_critic: true}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: {kind: ppo, gamma: 0.95, actor_hidden: [64, 32], critic_hidden: [128, 64, 32]}
    budget: {num_envs: 128, iterations: 200, checkpoint_every: 50}
  - name: evaluate
    kind: evaluate
    policies: [stepostone_planner, stepostone_state_only]
    # Table II's 4 trials, the same protocol over 16 courses (tighter intervals), and the gazebo-like domain.
    domains: [stepostone, stepostone-16, stepostone-gazebo-like]
    # The frozen controller's nominal gait (a zero residual, no planner) on the same trials: the floor of Table II.
    nominal_gait_row: true
