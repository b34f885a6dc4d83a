"""RLPD: a fresh DroQ agent in the target domain whose every minibatch mixes prior (offline) and new (online) data."""

from __future__ import annotations

import torch

from hilma.learn.droq import BatchSampler, DroQ
from hilma.learn.replay import ReplayBuffer
from hilma.spec.algorithm import RLPDSpec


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


class RLPD(DroQ):
    """DroQ from an RLPDSpec that adds its own transitions to `online` and updates on the offline/online mix."""

    def __init__(self, obs_dim: int, act_dim: int, spec: RLPDSpec, offline: ReplayBuffer, seed: int = 0):
        super().__init__(obs_dim, act_dim, spec, seed)
        self.offline = offline
        self.online = ReplayBuffer(spec.buffer_size, obs_dim, act_dim)
        self.sample_gen = torch.Generator().manual_seed(seed + 2)
        self.sample = mixed_sampler(offline, self.online, spec.offline_ratio, self.sample_gen)

    def update(self, sample: BatchSampler | None = None) -> dict[str, float]:
        return super().update(sample or self.sample)

    def state_dict(self) -> dict:
        """DroQ state plus the online buffer and the sampling RNG (the offline data is reloaded from its source)."""
        return {**super().state_dict(), "online": self.online.state_dict(), "sample_rng": self.sample_gen.get_state()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.online.load_state_dict(state["online"])
        self.sample_gen.set_state(state["sample_rng"])
