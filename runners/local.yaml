# Default runner: an embedded Ray started by `hilma run` on this machine, listening on 127.0.0.1 only
# (README.md, "Security"), MLflow in sqlite:///<artifacts>/mlflow.db. Resources are per job kind; jobs that
# fit run side by side.
name: local
address: null
num_cpus: null
tracking_uri: null
max_retries: 2
resources:
  stand: {num_cpus: 1}
  train_controller: {num_cpus: 2}
  train_planner: {num_cpus: 2}
  collect: {num_cpus: 2}  # its target domain steps its envs on sim.threads (2) worker threads
  motion_dataset: {num_cpus: 1}
  train_baseline: {num_cpus: 2}
  evaluate: {num_cpus: 2}  # the suites step their envs on sim.threads (2) worker threads
