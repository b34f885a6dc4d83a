# An existing Ray cluster. Ray has no authentication here, so a head on this machine should be loopback only:
#   RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 ray start --head --node-ip-address=127.0.0.1 --port=6379
# (Ray 2.61 swaps 127.0.0.1 for the machine's address, and then listens on every interface, unless that
# variable is 0; hilma sets it when it connects to a loopback address.) A cluster of several machines cannot
# be loopback: firewall its Ray ports (6379, 8265, 10001, 52365, 44217, 44227 and the random agent, raylet and
# worker ports) to the cluster's machines. See README.md, "Security".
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
