# The paper's operational-space locomotion controller (Sec. IV): PPO, MLP [128, 64, 32] ELU,
# CPG trot + Bezier residual goals resampled every 10 s, 80 s episodes. Shipped as pretrained:go1_trot.
name: go1_trot
description: HiLMa-Res task-independent locomotion controller for the Unitree Go1
seed: 0
stages:
  - name: controller
    kind: train_controller
    budget: {num_envs: 256, iterations: 5000, checkpoint_every: 50}
    eval_suite: controller-tracking
