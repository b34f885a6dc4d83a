# An existing Ray cluster (e.g. `ray start --head --node-ip-address=127.0.0.1 --port=6379`).
# Override the address with `hilma run SPEC --runner runners/cluster.yaml --set ...` or edit it here.
name: cluster
address: 127.0.0.1:6379
tracking_uri: null
max_retries: 2
resources:
  stand: {num_cpus: 1}
  train_controller: {num_cpus: 2}
  train_planner: {num_cpus: 2}
  collect: {num_cpus: 1}
  motion_dataset: {num_cpus: 1}
  train_baseline: {num_cpus: 2}
  evaluate: {num_cpus: 1}
