"""RLPD: a fresh DroQ agent in the target domain whose every minibatch mixes prior (offline) and new (online) data.

The agent is a plain DroQ; RLPD is its batch sampler (the planner job, hilma.run.jobs.navload, wires them).
"""

from __future__ import annotations

import torch

from hilma.learn.droq import BatchSampler
from hilma.learn.replay import ReplayBuffer


def mixed_sampler(offline: ReplayBuffer, online: ReplayBuffer, offline_ratio: float,
                  generator: torch.Generator | None = None) -> BatchSampler:
    """sample(n): round(offline_ratio * n) offline rows, then the rest online, concatenated (symmetric sampling).

    Fallback while the online buffer is young: it never contributes more rows than it holds (so 5 online
    transitions are not each repeated ~15 times in a batch of 256); the shortfall comes from the offline
    buffer, and the online share grows to its nominal size as data arrives. If one buffer is empty the
    other supplies the whole batch; both empty raises ValueError. Rows are drawn with replacement.
    """

    def sample(n: int) -> dict[str, torch.Tensor]:
        n_online = min(n - round(offline_ratio * n), len(online))
        if len(offline) == 0:
            n_online = n
        n_offline = n - n_online
        parts = [buf.sample(k, generator) for buf, k in ((offline, n_offline), (online, n_online)) if k > 0]
        if not parts:
            raise ValueError("both replay buffers are empty")
        return {key: torch.cat([p[key] for p in parts]) for key in parts[0]}

    return sample
