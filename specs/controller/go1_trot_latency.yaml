# The paper's controller (go1_trot.yaml) trained with 0-20 ms of action latency as well.
# [choice] The gazebo-like target domain delays joint targets by 20 ms; the paper randomises no latency.
# Measured with the shipped go1_trot there (BENCHMARKS.md): with a zero command it drifts backwards at
# 0.16 m/s (0.04 m/s without the latency), and the NavLoad base planner over it fell in 4 of 8 attempts
# (1 of 8 without the latency). This spec trains a candidate for planners that must transfer there.
extends: go1_trot.yaml
name: go1_trot_latency
description: HiLMa-Res locomotion controller for the Unitree Go1, trained with 0-20 ms of action latency
stages:
  - name: controller
    kind: train_controller
    randomization:
      dynamics: {enabled: true, latency_s: [0.0, 0.02]}
