# Every stage of specs/dribble.yaml's Dribble planner on the tuning suites (dribble-tracking-tune,
# dribble-uturn-tune: the reported protocols with other seeds), where each stage's reward was chosen; never reported.
#   hilma run specs/dribble_tune.yaml
# The stages are specs/dribble.yaml's jobs (the same hashes), so this trains nothing that spec has trained. The
# choices and what each stage changed: BENCHMARKS.md, from "The Dribble planner with the robot-ball heading term" on.
extends: dribble.yaml
name: dribble_tune
description: Every stage of the Dribble planner on the tuning suites
stages:
  - name: evaluate
    policies: [dribble_planner, dribble_direction, dribble_angle, dribble_walk, dribble_lateral,
               dribble_symmetric]
    domains: [dribble-tracking-tune, dribble-uturn-tune]
