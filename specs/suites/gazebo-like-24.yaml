# The gazebo-like suite with 6 attempts per goal (24 in all) instead of Table I's 2: the same physics and
# sensing, a tighter success estimate. With 8 attempts one policy has scored 25% and 62.5% on the same
# physics (only the load position noise differs between attempts), so compare planners here too.
extends: gazebo-like.yaml
name: gazebo-like-24
attempts_per_goal: 6
