# The U-turn of the paper's Fig. 5 in the planner's training sim: the commanded ball direction is 0 deg for
# 0-9.6 s, 90 deg to 18.1 s and 180 deg to 31.5 s, at 0.35 m/s ([choice]: the paper gives no speed; at 0.35 m/s
# the 8.5 s 90-deg leg is 3.0 m if tracked at once, so 3.3 m leaves room only for a sharp turn). 8 episodes with
# small start perturbations. Pass counts (each a rate with its 95% Wilson interval): the ball's path within 3.3 m
# along the 90-deg axis; mean direction error <= 20 deg over each segment's second half; each turn
# settled within 20 deg in <= 3 s; the ball within 1 m; no fall.
kind: dribble_uturn
name: dribble-uturn
episodes: 8
speed_m_s: 0.35
segments: [[0.0, 0.0], [9.6, 90.0], [18.1, 180.0]]
end_s: 31.5
max_width_m: 3.3
max_direction_error_deg: 20.0
max_turn_latency_s: 3.0
lost_ball_m: 1.0
moving_l1_m_s: 0.15
seed: 2025
