# Table I with the baselines trained so far, until specs/table1.yaml's three are: its table1 stage needs every
# baseline, so this evaluates HiLMa-Res (base planner zero-shot, RLPD in real-like) and Reward Shaping alone, with
# the same protocol and layout.
#   hilma run specs/table1_so_far.yaml --only table1_so_far   (trains nothing else: the jobs it needs are cached)
extends: table1.yaml
name: table1_so_far
description: Table I with the baselines trained so far (Reward Shaping)
stages:
  - name: table1_so_far
    kind: evaluate
    policies: [base_planner, reward_shaping, rlpd_planner]
    domains: [train, gazebo-like, gazebo-like-24, real-like]
    policy_domains:
      reward_shaping: [train, gazebo-like, gazebo-like-24]
      rlpd_planner: [real-like]
    train_protocol: gazebo-like-24
    layout: table1
