# The Dribble planner trained on the ball's velocity vector, chosen on suites that are never reported
# (dribble-tracking-tune, dribble-uturn-tune: the reported protocols with other seeds). What is kept goes into
# specs/dribble.yaml's dribble_planner (the same job, so its hash and its training carry over) and is reported there.
#   hilma run specs/dribble_velocity_reward.yaml
# Kept, both: specs/dribble.yaml has them, and this spec is its record.
# Against the first pretrained:dribble (job 33d1b854c9c2, before these two settings: its ball ran ~20-30 deg to
# one side of the command while the robot headed ~15-25 deg to the other, and its action std grew from 0.5 to ~1
# on the Bezier dims):
#   ball_velocity  DribbleBot's ball_vel term, exp(-|v_cmd - v_ball|^2 / 0.25): [choice] sigma 0.25 m^2/s^2, so
#                  that a 30 deg miss at the mean commanded 0.5 m/s costs a quarter of the term (ball_angle
#                  alone charges it 3%)
#   entropy_coef   0.001 (from 0.005): the entropy bonus outweighed what the Bezier dims' noise cost
extends: dribble.yaml
name: dribble_velocity_reward
description: The Dribble planner with DribbleBot's ball-velocity term and a smaller entropy bonus, on the tuning suites
stages:
  - name: dribble_planner
    task: {kind: dribble, rewards: {ball_velocity: {weight: 1.0, params: {sigma_m2_s2: 0.25}}}}
    algorithm: {kind: ppo, gamma: 0.95, entropy_coef: 0.001}
  - name: evaluate
    domains: [dribble-tracking-tune, dribble-uturn-tune]
