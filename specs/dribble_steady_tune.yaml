# A steadier ball direction for specs/dribble.yaml's last planner (dribble_symmetric), fine-tuned from it, chosen on
# suites that are never reported (dribble-tracking-tune, dribble-uturn-tune).
# dribble_steady ran (BENCHMARKS.md, "Dribble: a sharper direction term for a steadier ball"); dribble_steady_walk
# and dribble_steadier go on from it (pretrained:dribble_steady). One stage and its evaluation at a time:
#   hilma run specs/dribble_steady_tune.yaml --only dribble_steady_walk --only evaluate_steady_walk
#   hilma run specs/dribble_steady_tune.yaml --only dribble_steadier --only evaluate_steadier
#   hilma run specs/dribble_steady_tune.yaml   (it extends specs/dribble_tune.yaml, so it also evaluates, and if they
#                                               are not cached trains, specs/dribble.yaml's stages)
# That planner keeps each U-turn segment's mean direction error within 20 deg, but its ball's direction over single
# planner steps zig-zags with the trot's touches beyond 20 deg often enough that no turn's direction stays in the
# band (BENCHMARKS.md, "A left-right symmetric Dribble planner").
#   ball_angle_gauss  [choice] weight 2.0, sigma 15 deg (0.262 rad), from 1.0 and 20 deg: a 20-deg step keeps 17% of
#                     the term (37% before), so that the steps beyond the band cost more than the mean error does.
#   init_actor        the dribble_symmetric planner's actor and critic, with its symmetry; [choice] 300 iterations,
#                     as each stage's.
# dribble_steady_walk, from dribble_steady (run, not adopted: BENCHMARKS.md, same section):
#   robot_walk_angle  [choice] weight 2.0, sigma 10 deg (0.175 rad), from 1.0 and 20 deg: the robot's own walking
#                     direction strays from the command far more often than the ball's does, and far more than the
#                     controller's alone (BENCHMARKS.md, same section), so a steadier walk should steady the ball.
# dribble_steadier, from dribble_steady:
#   ball_angle_gauss  [choice] weight 3.0, sigma 10 deg (0.175 rad): a 20-deg step keeps 2% of the term, 10 deg 37%,
#                     since dribble_steady made the planner steps beyond the band rarer without removing them.
extends: dribble_tune.yaml
name: dribble_steady_tune
description: The Dribble planner fine-tuned for a steadier ball direction, on the tuning suites
stages:
  - name: dribble_steady
    kind: train_planner
    controller: controller
    init_actor: dribble_symmetric
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 2.0, params: {sigma_rad: 0.262, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    residual_lateral_offset: {weight: 1.0, params: {sigma_m: 0.03}}}}
    observation: &observation {history_steps: 0, privileged_critic: true}
    randomization: &randomization
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: &algorithm
      {kind: ppo, gamma: 0.95, entropy_coef: 0.001, symmetry: {data_augmentation: true, mirror_loss_coef: 1.0}}
    budget: &budget {num_envs: 256, iterations: 300, checkpoint_every: 50}
  - name: dribble_steady_walk
    kind: train_planner
    controller: controller
    init_actor: dribble_steady
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 2.0, params: {sigma_rad: 0.262, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 2.0, params: {sigma_rad: 0.175, min_speed_m_s: 0.15}},
                                    residual_lateral_offset: {weight: 1.0, params: {sigma_m: 0.03}}}}
    observation: *observation
    randomization: *randomization
    algorithm: *algorithm
    budget: *budget
  - name: dribble_steadier
    kind: train_planner
    controller: controller
    init_actor: dribble_steady
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 3.0, params: {sigma_rad: 0.175, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    residual_lateral_offset: {weight: 1.0, params: {sigma_m: 0.03}}}}
    observation: *observation
    randomization: *randomization
    algorithm: *algorithm
    budget: *budget
  - name: evaluate_steady
    kind: evaluate
    policies: [dribble_steady]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
  - name: evaluate_steady_walk
    kind: evaluate
    policies: [dribble_steady_walk]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
  - name: evaluate_steadier
    kind: evaluate
    policies: [dribble_steadier]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
