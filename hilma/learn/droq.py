"""DroQ: SAC with a dropout + LayerNorm Q ensemble and a high update-to-data ratio (walk_in_the_park recipe)."""

from __future__ import annotations

import copy
import math
from typing import Callable

import torch

from hilma.learn.networks import QEnsemble, TanhGaussianActor
from hilma.spec.algorithm import DroQSpec

BatchSampler = Callable[[int], dict[str, torch.Tensor]]  # n -> {obs, action, reward, next_obs, terminated}


class DroQ:
    """One `update` = `utd_ratio` critic steps (each on its own minibatch), then `actor_steps_per_update` (WITP: 1)
    actor and temperature steps, on the last `actor_steps_per_update` of those minibatches.

    Critic target: r + gamma * (1 - terminated) * (min_k Q'_k(s', a') - alpha * log pi(a'|s')), a' ~ pi(s'),
    k over `num_min_qs` target heads drawn at random each step. Actor loss: alpha * log pi - mean_k Q_k, plus
    an optional behaviour-cloning term (`bc_weight`, TD3+BC's form) toward the minibatch's actions. Dropout
    stays on in every critic evaluation (target and actor loss included), as in WITP. All randomness (init,
    dropout, action noise, head subsets) comes from `seed`; the runtime generator is part of `state_dict`, so
    a resumed agent continues exactly.
    """

    def __init__(self, obs_dim: int, act_dim: int, spec: DroQSpec, seed: int = 0):
        self.spec, self.act_dim = spec, act_dim
        self.target_entropy = spec.target_entropy if spec.target_entropy is not None else -act_dim / 2
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the caller's global RNG
            torch.manual_seed(seed)
            self.actor = TanhGaussianActor(obs_dim, act_dim, spec.actor_hidden, spec.actor_activations)
            self.critic = QEnsemble(obs_dim, act_dim, spec.critic_hidden, spec.num_qs, spec.critic_dropout,
                                    spec.critic_layer_norm)
        self.target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(spec.init_temperature), requires_grad=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=spec.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=spec.critic_lr, fused=True)
        self.temp_opt = torch.optim.Adam([self.log_alpha], lr=spec.temperature_lr)
        self.gen = torch.Generator().manual_seed(seed + 1)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.target.parameters())
        self._actor_params = list(self.actor.parameters())
        self.num_updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    @torch.no_grad()
    def act(self, obs, deterministic: bool = False) -> torch.Tensor:
        """Action(s) in [-1, 1] for obs of shape (obs_dim,) or (B, obs_dim)."""
        obs = torch.as_tensor(obs, dtype=torch.float32)
        if deterministic:
            return self.actor.deterministic(obs)
        return self.actor.sample(obs, self.gen)[0]

    def update(self, sample: BatchSampler) -> dict[str, float]:
        s = self.spec
        batches = [sample(s.batch_size) for _ in range(s.utd_ratio)]
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():  # the actor is fixed during the critic steps: one forward for all of them
            next_act, next_logp = self.actor.sample(torch.cat([b["next_obs"] for b in batches]), self.gen)
        critic_losses = []
        for k, b in enumerate(batches):
            rows = slice(k * s.batch_size, (k + 1) * s.batch_size)
            critic_losses.append(self._update_critic(b, next_act[rows], next_logp[rows], alpha))
        for b in batches[len(batches) - s.actor_steps_per_update:]:  # the last minibatch when there is one step
            actor_loss, q_mean, entropy = self._update_actor(b, alpha)
            temp_loss = self.log_alpha.exp() * (entropy - self.target_entropy)
            self.temp_opt.zero_grad(set_to_none=True)
            temp_loss.backward()
            self.temp_opt.step()
            alpha = self.log_alpha.detach().exp()
        self.num_updates += 1
        return {"critic_loss": float(torch.stack(critic_losses).mean()), "actor_loss": float(actor_loss),
                "q": float(q_mean), "entropy": float(entropy), "temperature": self.alpha,
                "temperature_loss": float(temp_loss.detach())}

    def _update_critic(self, b, next_act, next_logp, alpha) -> torch.Tensor:
        s = self.spec
        with torch.no_grad():
            heads = None if s.num_min_qs == s.num_qs else torch.randperm(s.num_qs, generator=self.gen)[: s.num_min_qs]
            next_q = self.target(b["next_obs"], next_act, heads, self.gen).min(0).values
            target = b["reward"] + s.gamma * (1.0 - b["terminated"]) * (next_q - alpha * next_logp)
        loss = (self.critic(b["obs"], b["action"], generator=self.gen) - target).square().mean()
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, s.tau)  # Polyak averaging
        return loss.detach()

    def _update_actor(self, b, alpha):
        act, logp = self.actor.sample(b["obs"], self.gen)
        q = self.critic(b["obs"], act, generator=self.gen).mean(0)
        loss = (alpha * logp - q).mean()
        if self.spec.bc_weight > 0:  # TD3+BC's term on the deterministic action, scaled by the batch's |Q|
            bc = (self.actor.deterministic(b["obs"]) - b["action"]).square().mean()
            loss = loss + self.spec.bc_weight * q.detach().abs().mean() * bc
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward(inputs=self._actor_params)  # critic grads are not needed (nor accumulated)
        self.actor_opt.step()
        return loss.detach(), q.detach().mean(), -logp.detach().mean()

    def state_dict(self) -> dict:
        """Networks, target, optimizers, temperature, RNG state: tensors/ints only (weights_only-loadable)."""
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "target": self.target.state_dict(), "actor_opt": self.actor_opt.state_dict(),
                "critic_opt": self.critic_opt.state_dict(), "temp_opt": self.temp_opt.state_dict(),
                "log_alpha": self.log_alpha.detach().clone(), "rng": self.gen.get_state(),
                "num_updates": self.num_updates}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target.load_state_dict(state["target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.temp_opt.load_state_dict(state["temp_opt"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.gen.set_state(state["rng"])
        self.num_updates = int(state["num_updates"])
