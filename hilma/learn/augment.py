"""Mirror augmentation for off-policy learners: each sampled transition is mirrored with probability 1/2."""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict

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


def ppo_mirror_augmentation(group_mirrors: dict[str, Mirror], action_mirror: Mirror) -> Callable:
    """rsl-rl-lib's Symmetry `data_augmentation_func`: (obs, actions) -> each with its mirror appended along the
    batch (originals first, then mirrors); obs is a TensorDict of observation groups, each mirrored by its own map
    in `group_mirrors`. Either may be None (rsl-rl mirrors only the actions, or only the observations, at times)."""

    def augment(env=None, obs=None, actions=None):
        out_obs = out_actions = None
        if obs is not None:
            missing = sorted(set(obs.keys()) - set(group_mirrors))
            if missing:
                raise ValueError(f"no mirror for observation group(s) {', '.join(missing)}")
            mirrored = TensorDict({key: group_mirrors[key](obs[key]) for key in obs.keys()}, batch_size=obs.batch_size)
            out_obs = torch.cat([obs, mirrored], dim=0)
        if actions is not None:
            out_actions = torch.cat([actions, action_mirror(actions)], dim=0)
        return out_obs, out_actions

    return augment
