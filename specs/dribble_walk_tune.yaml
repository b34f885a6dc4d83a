# A walk-direction term on the Dribble planner of specs/dribble_angle_tune.yaml, fine-tuned from it, chosen on suites
# that are never reported (dribble-tracking-tune, dribble-uturn-tune).
#   hilma run specs/dribble_walk_tune.yaml
# On the U-turn that planner faces the command but walks to the right of where it faces (its CPG command asks for
# almost no sideways speed: its Bezier residual carries the body), and the ball goes where the robot walks, so the
# direction leaves the 20-deg band again and again and no turn settles within 3 s (BENCHMARKS.md, "The Dribble
# planner walks right of where it faces").
#   robot_walk_angle  [choice] weight 1.0, sigma 20 deg (0.349 rad), as ball_angle_gauss: the robot's own direction,
#                     which answers the CPG command at once, where the ball's answers it only through contacts.
#   init_actor        the dribble_angle planner's actor and critic; [choice] 300 iterations, as that stage's.
extends: dribble_angle_tune.yaml
name: dribble_walk_tune
description: The Dribble planner fine-tuned to walk where the ball is to go, on the tuning suites
stages:
  - name: dribble_walk
    kind: train_planner
    controller: controller
    init_actor: dribble_angle
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}},
                                    robot_walk_angle: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}}}}
    observation: {history_steps: 0, privileged_critic: true}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  - name: evaluate_walk
    kind: evaluate
    policies: [dribble_walk]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
