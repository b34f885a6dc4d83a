# dribble-uturn's protocol (Fig. 5's schedule at 0.35 m/s, the same pass bars) with its own seed for the start
# perturbations, for choosing how the Dribble planner is trained; never reported
# (specs/dribble_velocity_reward.yaml).
kind: dribble_uturn
name: dribble-uturn-tune
episodes: 8
speed_m_s: 0.35
segments: [[0.0, 0.0], [9.6, 90.0], [18.1, 180.0]]
end_s: 31.5
max_width_m: 3.3
max_direction_error_deg: 20.0
max_turn_latency_s: 3.0
lost_ball_m: 1.0
moving_l1_m_s: 0.15
seed: 7003
