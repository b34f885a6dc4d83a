# The Dribble planner with DribbleBot's robot_ball_yaw term beside the shipped reward, chosen on suites that are
# never reported (dribble-tracking-tune, dribble-uturn-tune: the reported protocols with other seeds). What is kept
# goes into specs/dribble.yaml's dribble_planner (the same job, so its hash and its training carry over).
#   hilma run specs/dribble_heading_reward.yaml
# Against the shipped planner (pretrained:dribble, ball_velocity and entropy_coef 0.001 in): its ball follows the
# command within ~10-15 deg on the U-turn's segments, but the robot walks ~90 deg off the ball's direction and
# pushes the ball with its side, and its turns take 5-9 s (bar 3 s; BENCHMARKS.md, "The Dribble planner's
# ball-velocity reward").
#   robot_ball_yaw  DribbleBot's dribbling_robot_ball_yaw, exp(-2 ((1 - u.c) + (1 - u.h))): the robot behind the
#                   ball along the command and facing it. [choice] weight 1.0, as each ball term here (DribbleBot
#                   gives it the same scale as its ball terms); sigma 2.0, DribbleBot's.
extends: dribble.yaml
name: dribble_heading_reward
description: The Dribble planner with DribbleBot's robot-ball heading term, on the tuning suites
stages:
  - name: dribble_planner
    task: {kind: dribble, rewards: {robot_ball_yaw: {weight: 1.0, params: {sigma: 2.0}}}}
  - name: evaluate
    domains: [dribble-tracking-tune, dribble-uturn-tune]
