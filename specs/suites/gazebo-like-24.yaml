# The gazebo-like suite with 6 attempts per goal (24 in all) instead of Table I's 2: the same physics and
# sensing, a tighter success estimate. Only the load position noise differs between attempts, and an
# 8-attempt figure moves by an attempt or two with any small difference, so compare planners here too
# (BENCHMARKS.md, "RLPD behaviour cloning and attempts that end at the goal").
extends: gazebo-like.yaml
name: gazebo-like-24
attempts_per_goal: 6
