# Faster, truer turns for specs/dribble.yaml's dribble_angle planner, fine-tuned from it again, chosen on suites that
# are never reported (dribble-tracking-tune, dribble-uturn-tune). Not adopted: stopped at 150 of its 300 iterations,
# worse on both tuning suites (BENCHMARKS.md, "The Dribble planner walks right of where it faces").
#   hilma run specs/dribble_turn_tune.yaml   (it extends specs/dribble_tune.yaml, so it also evaluates, and if they
#                                             are not cached trains, specs/dribble.yaml's stages)
# That planner's ball rolled right of the robot's heading on the U-turn, and its turns were slow.
#   command_resample_s  [choice] 4 s (DribbleBot's 7): a new command, and so a turn, almost twice as often, so that
#                       the seconds after a change are a larger share of what PPO learns from.
#   robot_ball_yaw      [choice] weight 0.5 (from 1.0): facing off the command to aim the ball, and going round the
#                       ball in a turn, cost half as much as before.
#   ball_angle_gauss    [choice] weight 2.0, sigma 15 deg (0.262 rad): a 15-deg miss keeps exp(-1) of the term, so
#                       the gradient is steep where the band's edge (20 deg) is.
#   init_actor          the dribble_angle planner's actor and critic; [choice] 300 iterations, as that stage's.
extends: dribble_tune.yaml
name: dribble_turn_tune
description: The Dribble planner fine-tuned for sharper turns and a truer ball direction, on the tuning suites
stages:
  - name: dribble_turn
    kind: train_planner
    controller: controller
    init_actor: dribble_angle
    task: {kind: dribble, command_resample_s: 4.0,
           rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                     robot_ball_yaw: {weight: 0.5, params: {sigma: 2.0}},
                     ball_angle_gauss: {weight: 2.0, params: {sigma_rad: 0.262, min_speed_m_s: 0.15}}}}
    observation: {history_steps: 0, privileged_critic: true}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  - name: evaluate_turn
    kind: evaluate
    policies: [dribble_turn]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
