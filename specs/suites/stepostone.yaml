# Table II's protocol in the planner's training sim (its physics, an exact depth image): 4 trials side by side,
# each its own course of stones (seeded by the suite's seed and the trial's index), 20 s at the task's forward
# speed, to the course's end or a fall. Per trial: stones passed (both hind feet beyond the stone's far face),
# stones stepped on or hit (each stone once), % avoided = 1 - hit / passed, falls (hilma/eval/stepostone.py).
kind: stepostone
name: stepostone
trials: 4
trial_length_s: 20.0
seed: 2026
