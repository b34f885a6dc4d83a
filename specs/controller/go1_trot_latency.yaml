# The paper's controller (go1_trot.yaml) trained with 0-20 ms of action latency as well.
# [choice] The gazebo-like target domain delays joint targets by 20 ms; the paper randomises no latency.
# With that latency the shipped go1_trot drifts backwards at a zero command there, and the NavLoad base
# planner over it falls (BENCHMARKS.md, "Latency-trained controller" and "What makes the shipped base fall
# on gazebo-like"). This spec trains a candidate for planners that must transfer there.
extends: go1_trot.yaml
name: go1_trot_latency
description: HiLMa-Res locomotion controller for the Unitree Go1, trained with 0-20 ms of action latency
stages:
  - name: controller
    kind: train_controller
    randomization:
      dynamics: {enabled: true, latency_s: [0.0, 0.02]}
