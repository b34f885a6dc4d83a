# A sharper ball-direction reward on the heading-reward Dribble planner, fine-tuned from it instead of trained again
# from scratch, chosen on suites that are never reported (dribble-tracking-tune, dribble-uturn-tune).
#   hilma run specs/dribble_direction_tune.yaml
# The heading-reward planner (specs/dribble_heading_reward.yaml) faces the command, but its ball rolls ~40 deg
# clockwise of its heading: ball_velocity at sigma 0.25 charges a 40-deg miss at 0.35 m/s ~20% of its weight,
# ball_angle ~5%, while robot_ball_yaw pays in full for the robot behind the ball and facing it.
#   ball_velocity  [choice] weight 2.0, sigma 0.1 m^2/s^2: at 0.35 m/s the same 40-deg miss costs ~44% of the term
#                  (twice the weight: ~0.9 of reward per step against ~0.2), a 20-deg one ~14%; at 1 m/s a 20-deg
#                  miss still leaves ~30% (a gradient at every commanded speed).
#   init_actor     the heading-reward planner's actor and critic (its job is cached: the same stage as that spec's);
#                  the optimizer starts afresh. [choice] 300 iterations (1.8M planner steps).
extends: dribble_heading_reward.yaml
name: dribble_direction_tune
description: The heading-reward Dribble planner fine-tuned with a sharper ball-direction reward, on the tuning suites
stages:
  - name: dribble_direction
    kind: train_planner
    controller: controller
    init_actor: dribble_planner
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}}}}
    observation: {history_steps: 0, privileged_critic: true}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  # The inherited `evaluate` is the heading-reward planner's own (cached); this one evaluates the fine-tuned planner.
  - name: evaluate_direction
    kind: evaluate
    policies: [dribble_direction]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
