"""Mirror augmentation for off-policy learners: each sampled transition is mirrored with probability 1/2."""

from __future__ import annotations

from typing import Callable

import torch

from hilma.learn.droq import BatchSampler

Mirror = Callable[[torch.Tensor], torch.Tensor]


def mirrored_sampler(sample: BatchSampler, obs_mirror: Mirror, action_mirror: Mirror,
                     generator: torch.Generator | None = None) -> BatchSampler:
    """sample(n) with a random half of the rows replaced by their mirror (obs, action, next obs; the reward
    and termination of a symmetric task are the mirror's too). The buffers keep only what was collected."""

    def mirrored(n: int) -> dict[str, torch.Tensor]:
        b = dict(sample(n))
        flip = (torch.rand(n, generator=generator) < 0.5)[:, None]
        b["obs"] = torch.where(flip, obs_mirror(b["obs"]), b["obs"])
        b["next_obs"] = torch.where(flip, obs_mirror(b["next_obs"]), b["next_obs"])
        b["action"] = torch.where(flip, action_mirror(b["action"]), b["action"])
        return b

    return mirrored
