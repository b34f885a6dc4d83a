# RLPD's spread over seeds in its target domain: the shipped experiment's RLPD stage swept over seeds 0-2 on
# the same cached base and prior data (seed 0 is the shipped rlpd_planner), each evaluated on real-like with
# the zero-shot base beside it. Aggregated per method over the seeds (mean, Student-t 95% interval).
extends: navload_rlpd.yaml
name: navload_rlpd_seeds
sweep:
  stages.rlpd_planner.seed: [0, 1, 2]
stages:
  - name: evaluate
    kind: evaluate
    policies: [base_planner, rlpd_planner]
    domains: [real-like]
