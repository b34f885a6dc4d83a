# A speed-independent direction term on the fine-tuned Dribble planner of specs/dribble_direction_tune.yaml, fine-tuned
# from it again, chosen on suites that are never reported (dribble-tracking-tune, dribble-uturn-tune).
#   hilma run specs/dribble_angle_tune.yaml
# ball_velocity's cost of a direction miss shrinks with the commanded speed (|v_cmd - v_ball| is 2 s sin(err/2)), so at
# the U-turn's 0.35 m/s a 30-deg miss costs the sharper ball_velocity ~28% of its weight, at 1 m/s ~93%.
#   ball_angle_gauss  [choice] weight 1.0, sigma 20 deg (0.349 rad): a 20-deg miss costs 63% of the term, a 30-deg one
#                     89%, at any commanded speed of at least 0.15 m/s (the evaluation's moving filter).
#   init_actor        the dribble_direction planner's actor and critic; [choice] 300 iterations, as that stage's.
extends: dribble_direction_tune.yaml
name: dribble_angle_tune
description: The direction-tuned Dribble planner fine-tuned with a speed-independent ball-direction term, on the tuning suites
stages:
  - name: dribble_angle
    kind: train_planner
    controller: controller
    init_actor: dribble_direction
    task: {kind: dribble, rewards: {ball_velocity: {weight: 2.0, params: {sigma_m2_s2: 0.1}},
                                    robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}},
                                    ball_angle_gauss: {weight: 1.0, params: {sigma_rad: 0.349, min_speed_m_s: 0.15}}}}
    observation: {history_steps: 0, privileged_critic: true}
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    budget: {num_envs: 256, iterations: 300, checkpoint_every: 50}
  - name: evaluate_angle
    kind: evaluate
    policies: [dribble_angle]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
