# A cluster: its three pieces, each a service every node reaches (README.md, "Running on a cluster", says how to
# start them; tests/test_cluster.py runs all three on one machine and kills a node mid-job).
#
# 1. Ray: `address`, the head's GCS port. Ray has no authentication here, so a head on this machine should be
#    loopback only:
#      RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 ray start --head --node-ip-address=127.0.0.1 --port=6379
#    (Ray 2.61 swaps 127.0.0.1 for the machine's address, and then listens on every interface, unless that
#    variable is 0; hilma sets it when it connects to a loopback address.) A cluster of several machines cannot
#    be loopback: firewall its Ray ports (6379, 8265, 10001, 52365, 44217, 44227 and the random agent, raylet and
#    worker ports) to the cluster's machines. See README.md, "Security".
# 2. Tracking: `tracking_uri`, an MLflow server (`mlflow server`, a database behind it, `--serve-artifacts` so
#    that every node uploads run artifacts through it). A server cannot delete metric points: a job resumed after
#    a kill keeps the points its killed attempt logged past the checkpoint and logs only after them (one point
#    per step; a resumed job computes the same values). null = sqlite in the driver's --artifacts folder, which
#    only jobs on the driver's machine can write.
# 3. Artifact store: `artifact_store`, where job folders (results, checkpoints, leases) live. `url:
#    s3://BUCKET/PREFIX` is an S3-compatible object store (`endpoint_url` for MinIO or another server, none for
#    AWS); credentials come from each node's environment (AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY, or
#    AWS_PROFILE), never from this file. Jobs work in a node-local `staging` folder and sync with the store: a
#    checkpoint is in the store before the job goes on, a result once everything of its job is. The store must
#    honour conditional requests (If-None-Match / If-Match), which the job leases use; hilma checks before a run.
#    `url: /PATH` is a shared filesystem every node mounts at that path instead. null = the driver's --artifacts.
#
# `resources.KIND.prefer: RESOURCE` sends jobs of that kind to a live node started with that custom resource
# (`ray start --resources '{"RESOURCE": 1}'`), and to any other node while none is alive (soft node affinity):
# a job whose node dies is retried elsewhere (max_retries) and resumes from its checkpoints in the store.
# Override a field by copying this file, or pass another with `hilma run SPEC --runner FILE`.
name: cluster
address: 127.0.0.1:6379
tracking_uri: http://127.0.0.1:5000
artifact_store:
  url: s3://hilma/artifacts
  endpoint_url: http://127.0.0.1:9000
  staging: null  # <temp dir>/hilma-staging/<Ray node id>
max_retries: 2
resources:
  stand: {num_cpus: 1}
  train_controller: {num_cpus: 2}
  train_planner: {num_cpus: 2}
  collect: {num_cpus: 2}  # its target domain steps its envs on sim.threads (2) worker threads
  motion_dataset: {num_cpus: 1}
  train_baseline: {num_cpus: 2}
  evaluate: {num_cpus: 2}  # the suites step their envs on sim.threads (2) worker threads
