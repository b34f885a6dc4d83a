# A cost on the Bezier residual's mean lateral offset for specs/dribble.yaml's last planner (dribble_walk), fine-tuned
# from it, chosen on suites that are never reported (dribble-tracking-tune, dribble-uturn-tune).
#   hilma run specs/dribble_lateral_tune.yaml   (it extends specs/dribble_tune.yaml, so it also evaluates, and if they
#                                                are not cached trains, specs/dribble.yaml's stages)
# That planner lands its feet to one side of the nominal trot (every lateral point of both pairs' swing curves), walks
# sideways at slow speeds and sends the ball that way; the U-turn fails on it (BENCHMARKS.md, "The Dribble planner
# walks right of where it faces").
#   residual_lateral_offset  [choice] weight 1.0, sigma 0.03 m: a mean lateral point of 3 cm keeps exp(-1) of the
#                            term; each curve may still reach out to the ball, so long as the pairs' curves balance.
#   init_actor               the dribble_walk planner's actor and critic; [choice] 300 iterations, as each stage's.
extends: dribble_tune.yaml
name: dribble_lateral_tune
description: The Dribble planner fine-tuned to land its feet beside the nominal trot on average, on the tuning suites
stages:
  - name: dribble_lateral
    kind: train_planner
    controller: controller
    init_actor: dribble_walk
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    residual_lateral_offset: {weight: 1.0, params: {sigma_m: 0.03}}}}
    observation: {history_steps: 0, privileged_critic: true}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  - name: evaluate_lateral
    kind: evaluate
    policies: [dribble_lateral]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
