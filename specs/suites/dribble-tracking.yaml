# Dribble command tracking in the planner's training sim (its physics; the ball's mass and drag drawn per episode
# from the training ranges with this suite's seed; no kicks, re-placements or stale ball observations).
# 16 episodes x 40 s, a new command (speed, direction) from the training ranges every 7 s. Measures: ball-velocity
# RMSE from 3 s after each command on, mean direction error while the ball (and the command) moves at
# |v_x| + |v_y| >= 0.15 m/s, robot-ball distance, ball lost (> 1 m away), falls (hilma/eval/dribble.py).
kind: dribble_tracking
name: dribble-tracking
episodes: 16
episode_length_s: 40.0
settle_s: 3.0
lost_ball_m: 1.0
moving_l1_m_s: 0.15
seed: 2024
