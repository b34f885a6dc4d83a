"""`ray start --address ...` for a second Ray node on this machine that listens on loopback only, as the two-node
cluster test needs (tests/test_cluster.py): `python tests/ray_loopback_node.py start --address=127.0.0.1:PORT
--node-ip-address=127.0.0.1 ...`, run with RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 in its environment.

Ray 2.61 keeps a loopback node IP only while that flag is 0 (else it swaps 127.0.0.1 for the machine's address,
and its processes listen on every interface), and the same flag makes `ray start` refuse to join a cluster (see
hilma/run/scheduler.py, _loopback_ray). Here the joining command alone sees the flag on, with a loopback address
kept as it is; the node's own processes (raylet, agents, workers) start with the flag 0 from the environment and
bind 127.0.0.1. A cluster of several machines needs none of this: its nodes are not loopback.
"""

from __future__ import annotations

import sys

from ray._private import ray_constants, services

services.resolve_ip_for_localhost = lambda host: host  # a loopback head is dialled as 127.0.0.1
ray_constants.ENABLE_RAY_CLUSTER = True  # `ray start --address`: join

from ray.scripts.scripts import main  # noqa: E402 - after the two settings above

if __name__ == "__main__":
    sys.exit(main())
