# The Dribble planner trained on the ball's velocity vector, chosen on suites that are never reported
# (dribble-tracking-tune, dribble-uturn-tune: the reported protocols with other seeds): the previous pretrained:dribble
# (job a5d10e1f47dc), shipped until specs/dribble.yaml's planner became a chain of fine-tuned stages; this spec is
# its record and stands alone, so that specs/dribble.yaml's later changes leave it as it was.
#   hilma run specs/dribble_velocity_reward.yaml
# Both settings are in specs/dribble.yaml's first stage.
# Against the first pretrained:dribble (job 33d1b854c9c2, before these two settings: its ball ran ~20-30 deg to
# one side of the command while the robot headed ~15-25 deg to the other, and its action std grew from 0.5 to ~1
# on the Bezier dims):
#   ball_velocity  DribbleBot's ball_vel term, exp(-|v_cmd - v_ball|^2 / 0.25): [choice] sigma 0.25 m^2/s^2, so
#                  that a 30 deg miss at the mean commanded 0.5 m/s costs a quarter of the term (ball_angle
#                  alone charges it 3%)
#   entropy_coef   0.001 (from 0.005): the entropy bonus outweighed what the Bezier dims' noise cost
extends: controller/go1_trot.yaml
name: dribble_velocity_reward
description: The Dribble planner with DribbleBot's ball-velocity term and a smaller entropy bonus, on the tuning suites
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
    task: {kind: dribble, rewards: {ball_velocity: {weight: 1.0, params: {sigma_m2_s2: 0.25}}}}
    # The planner acts once per swing phase, as NavLoad's (planner_interval: swing_phase; a Bezier curve is one
    # swing's). The critic also sees the privileged blocks of DribbleTask.critic_blocks: the drag coefficient, the
    # ball's mass, the ball's and the base's planar velocity, the ball's true position.
    observation: {history_steps: 0, privileged_critic: true}
    # [choice] Action latency of 0-10 ms per episode in the training sim, nothing else randomised (the gazebo-like
    # domain has 20 ms): NavLoad's base planner kept its training-sim success with it and stopped falling on
    # gazebo-like (BENCHMARKS.md, "Training-sim randomization for the base planner").
    randomization:
      dynamics: {enabled: true, kp_scale: [1, 1], kd_scale: [1, 1], friction: [1, 1], base_mass_add_kg: [0, 0],
                 push_max_vel_m_s: 0.0, latency_s: [0.0, 0.01]}
    # [choice] gamma 0.95 per planner step (~0.25 s): a 5 s horizon, past the ~3 s a 180-degree turn of the ball
    # takes (DribbleBot's 0.99 at 50 Hz is 2 s); the rest is legged_gym's PPO as the controller's, but for
    # [choice] entropy_coef 0.001 (legged_gym: 0.005): at 0.005 the Bezier dims' action noise grew instead of
    # shrinking (BENCHMARKS.md, "`pretrained:dribble`'s direction offset").
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
    # [choice] 256 envs x 24 planner steps x 1,000 iterations = 6.1M planner steps, about 14x the NavLoad base
    # planner's 448k transitions (PPO is the less sample-efficient learner; BENCHMARKS.md, "Dribble planner
    # throughput").
    budget: {num_envs: 256, iterations: 1000, checkpoint_every: 50}
  - name: evaluate
    kind: evaluate
    policies: [dribble_planner]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
