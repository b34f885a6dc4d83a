# dribble-tracking's protocol with its own seed (other starts, commands, ball masses and drags), for choosing how
# the Dribble planner is trained; never reported (specs/dribble_velocity_reward.yaml).
kind: dribble_tracking
name: dribble-tracking-tune
episodes: 16
episode_length_s: 40.0
settle_s: 3.0
lost_ball_m: 1.0
moving_l1_m_s: 0.15
seed: 7002
