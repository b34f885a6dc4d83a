# real-like without its localization gap: the same sliding load, physics, goals and seed, the load's position noise
# 0.03 m near it as far from it. Diagnostic, not a target domain: beside real-like it separates what the noise costs
# from what the load and physics cost (BENCHMARKS.md, "RLPD seeds in real-like with the load sliding").
extends: real-like.yaml
name: real-like-quiet
position_noise: {far_std_m: 0.03, near_std_m: 0.03, near_radius_m: 0.8}
