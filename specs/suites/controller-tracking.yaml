# Controller tracking suite: goals sampled from the paper's Bezier/CPG ranges every 10 s,
# fixed seeds, 80 s episodes, training physics without dynamics randomization.
kind: tracking
name: controller-tracking
episodes: 8
episode_length_s: 80.0
resample_interval_s: 10.0
seed: 12345
num_envs: 8
