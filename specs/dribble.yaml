# The paper's Dribble task (Sec. V-A, V-B; Fig. 5): the frozen controller (pretrained:go1_trot's job) -> a PPO
# planner (rsl-rl-lib, MLP [128, 64, 32] ELU as the paper's) dribbling a ball at a commanded speed and direction in
# the training sim with DribbleBot's ball, drag (F = -c v|v| on x, y at every physics step) and perturbations ->
# evaluation on command tracking and Fig. 5's U-turn, in the training sim and in Dribble's gazebo-like domain.
# The planner is trained in six stages, each starting from the one before (init_actor: its actor and critic, a
# fresh optimizer), each adding what the one before lacked on the tuning suites (dribble-tracking-tune,
# dribble-uturn-tune; never reported): specs/dribble_tune.yaml evaluates every stage there, BENCHMARKS.md has why.
#   hilma run specs/dribble.yaml
extends: controller/go1_trot.yaml
name: dribble
description: HiLMa-Res Dribble with PPO over the frozen controller, evaluated on tracking and the U-turn
stages:
  - name: dribble_planner
    kind: train_planner
    controller: controller
    # DribbleTask's defaults (hilma/spec/tasks/dribble.py): DribbleBot's ball (r 0.0889 m, 0.16-0.25 kg), drag c in
    # [0.1, 0.8] drawn per episode and every 15 s, kicks, re-placements and a stale ball observation, commands
    # (speed 0-1 m/s, any direction) every 7 s, 40 s episodes; the reward 1.0 ball_speed + 1.0 ball_angle + 0.5
    # exp(-2 d_ball); observations egocentric with a 4-step history of robot and ball positions (no velocity).
    # [choice] Plus DribbleBot's ball_vel term, exp(-|v_cmd - v_ball|^2 / 0.25): without it the planner learnt a
    # one-sided push with the ball off the command (BENCHMARKS.md, "The Dribble planner's ball-velocity reward").
    # [choice] Plus DribbleBot's robot_ball_yaw, exp(-2 ((1 - u.c) + (1 - u.h))): the robot behind the ball along
    # the command and facing it, weight 1.0 as each ball term, sigma 2.0 (DribbleBot's); without it the planner
    # pushed the ball with its side (BENCHMARKS.md, "The Dribble planner with the robot-ball heading term").
    task: {kind: dribble, rewards: {ball_velocity: {weight: 1.0, params: {sigma_m2_s2: 0.25}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}}}}
    # The planner acts once per swing phase, as NavLoad's (planner_interval: swing_phase; a Bezier curve is one
    # swing's). The critic also sees the privileged blocks of DribbleTask.critic_blocks: the drag coefficient, the
    # ball's mass, the ball's and the base's planar velocity, the ball's true position.
    observation: &observation {history_steps: 0, privileged_critic: true}
    # [choice] Action latency of 0-10 ms per episode in the training sim, nothing else randomised (the gazebo-like
    # domain has 20 ms): NavLoad's base planner kept its training-sim success with it and stopped falling on
    # gazebo-like (BENCHMARKS.md, "Training-sim randomization for the base planner").
    randomization: &randomization
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    # [choice] gamma 0.95 per planner step (~0.25 s): a 5 s horizon, past the ~3 s a 180-degree turn of the ball
    # takes (DribbleBot's 0.99 at 50 Hz is 2 s); the rest is legged_gym's PPO as the controller's, but for
    # [choice] entropy_coef 0.001 (legged_gym: 0.005): at 0.005 the Bezier dims' action noise grew instead of
    # shrinking (BENCHMARKS.md, "`pretrained:dribble`'s direction offset").
    algorithm: &algorithm {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    # [choice] 256 envs x 24 planner steps x 1,000 iterations = 6.1M planner steps (BENCHMARKS.md, "Dribble planner
    # throughput"). A longer budget continues this job's last checkpoint, as a controller's does.
    budget: {num_envs: 256, iterations: 1000, checkpoint_every: 50}
  # [choice] A sharper ball_velocity, weight 2.0 and sigma 0.1 m^2/s^2 (from 1.0 and 0.25): the planner above faced
  # the command but its ball rolled clockwise of its heading, a miss the softer term charged little at slow commands.
  # 300 iterations (1.8M planner steps) from its actor and critic.
  - name: dribble_direction
    kind: train_planner
    controller: controller
    init_actor: dribble_planner
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}}}}
    observation: *observation
    randomization: *randomization
    algorithm: *algorithm
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  # [choice] ball_angle_gauss, exp(-(err / 20 deg)^2) under commands of at least 0.15 m/s: a direction term whose
  # cost does not shrink with the commanded speed, as ball_velocity's does (|v_cmd - v_ball| is 2 s sin(err / 2)).
  # Weight 1.0, 300 iterations from dribble_direction.
  - name: dribble_angle
    kind: train_planner
    controller: controller
    init_actor: dribble_direction
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}}}}
    observation: *observation
    randomization: *randomization
    algorithm: *algorithm
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  # [choice] robot_walk_angle, the same form on the robot's own velocity: the planner above faced the command but
  # walked to the right of where it faced, its Bezier residual carrying the body, and the ball went where it walked
  # (BENCHMARKS.md, "The Dribble planner walks right of where it faces"). Weight 1.0, 300 iterations from
  # dribble_angle.
  - name: dribble_walk
    kind: train_planner
    controller: controller
    init_actor: dribble_angle
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}}}}
    observation: *observation
    randomization: *randomization
    algorithm: *algorithm
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  # [choice] residual_lateral_offset, exp(-(mean lateral point of both pairs' Bezier curves / 3 cm)^2): the planner
  # above still landed every lateral point of both pairs' swing curves to the right of the nominal trot, so that it
  # walked sideways at slow speeds (BENCHMARKS.md, "A cost on the residual's mean lateral offset"); each curve may
  # still reach out to the ball, so long as the pairs' curves balance. Weight 1.0, 300 iterations from dribble_walk.
  - name: dribble_lateral
    kind: train_planner
    controller: controller
    init_actor: dribble_walk
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    residual_lateral_offset: {weight: 1.0, params: {sigma_m: 0.03}}}}
    observation: *observation
    randomization: *randomization
    algorithm: *algorithm
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  # [choice] Left-right symmetry in PPO's update (algorithm.symmetry: rsl-rl-lib's Symmetry extension, Mittal et
  # al., ICRA 2024, over hilma's planner mirror): data augmentation, each minibatch with its mirror, and a mirror
  # loss of weight 1.0, the actor's mean on a mirrored observation against the mirror of its mean, so that the
  # asymmetric start is pulled toward the mirror, not only trained on it. The task is mirror-symmetric (commands in
  # every direction, symmetric rewards); the planner above still walked sideways at the U-turn's speed, and the
  # mirror pulls the policy toward walking where it faces in a symmetric situation (BENCHMARKS.md, "A left-right
  # symmetric Dribble planner"). The same reward, 300 iterations from dribble_lateral. This is pretrained:dribble.
  - name: dribble_symmetric
    kind: train_planner
    controller: controller
    init_actor: dribble_lateral
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    residual_lateral_offset: {weight: 1.0, params: {sigma_m: 0.03}}}}
    observation: *observation
    randomization: *randomization
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001, symmetry: {data_augmentation: true, mirror_loss_coef: 1.0}}
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  - name: evaluate
    kind: evaluate
    policies: [dribble_symmetric]
    # Each suite names its physics: dribble-tracking / dribble-uturn run in the planner's training sim,
    # the -gazebo-like ones in Dribble's gazebo-like domain (specs/suites/dribble-*.yaml).
    domains: [dribble-tracking, dribble-uturn, dribble-tracking-gazebo-like, dribble-uturn-gazebo-like]
