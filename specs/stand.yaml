# The cheapest real job: the Go1 standing under joint PD for 2 s in MuJoCo. Proves the runner,
# the cache and MLflow tracking end to end in seconds.
name: stand
description: Go1 standing under PD (runner self-test)
seed: 0
stages:
  - name: stand
    kind: stand
    duration_s: 2.0
    num_envs: 4
