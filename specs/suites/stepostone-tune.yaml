# Table II's protocol (stepostone.yaml) over 16 courses of its own seed, for choosing how the StepOStone planners
# are trained (their budget); never reported.
extends: stepostone.yaml
name: stepostone-tune
trials: 16
seed: 7005
