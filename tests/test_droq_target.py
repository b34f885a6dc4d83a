"""DroQ's critic update by hand: the Bellman target (terminal masking, min over a random subset of target heads,
the entropy term) and Polyak averaging of the target network, checked against values computed in the test.

The target is not returned by DroQ, so the tests read it off the critic loss: with the online critic's last
layer zeroed, every Q(s, a) is exactly 0, the loss is mean_k,i (0 - y_i)^2 over num_qs * B entries, and its
gradient with respect to the critic's output is -2 y_i / (num_qs * B). With num_qs * B a power of two that
scaling is exact in float32, so y is recovered bit for bit.
"""

from __future__ import annotations

import copy

import pytest
import torch

from hilma.learn.droq import DroQ
from hilma.spec.algorithm import DroQSpec

torch.set_num_threads(1)

OBS, ACT, B = 3, 2, 8
SMALL = dict(actor_hidden=(16, 16), actor_activations=("relu", "tanh"), critic_hidden=(16, 16), batch_size=B,
             utd_ratio=1)
TERMINATED = torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0])


def _batch(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(B, OBS, generator=g), "action": torch.rand(B, ACT, generator=g) * 2 - 1,
            "reward": torch.randn(B, generator=g) * 2, "next_obs": torch.randn(B, OBS, generator=g),
            "terminated": TERMINATED.clone()}


class Probe:
    """Records, for one `update`, the target heads evaluated, the next-action log-probs, and the target y."""

    def __init__(self, agent: DroQ, head_values: torch.Tensor):
        self.agent, self.head_values = agent, head_values
        self.heads: list = []
        self.logps: list[torch.Tensor] = []
        self.q_grads: list[torch.Tensor] = []
        target_forward, actor_sample = agent.target.forward, agent.actor.sample

        def forward(obs, act, heads=None, generator=None):
            self.heads.append(None if heads is None else heads.clone())
            return target_forward(obs, act, heads, generator)

        def sample(obs, generator=None):
            out = actor_sample(obs, generator)
            self.logps.append(out[1].detach().clone())
            return out

        def on_critic(module, args, output):
            if output.requires_grad:
                output.register_hook(lambda g: self.q_grads.append(g.detach().clone()))

        agent.target.forward = forward
        agent.actor.sample = sample
        agent.critic.register_forward_hook(on_critic)

    def update(self, batch) -> torch.Tensor:
        """One update on `batch`, with Q(s, a) = 0 and target head k = head_values[k] for every input; y (B,)."""
        agent = self.agent
        with torch.no_grad():  # the last layer alone decides the output: zero weights, a bias per head
            agent.critic.weights[-1].zero_()
            agent.critic.biases[-1].zero_()
            agent.target.weights[-1].zero_()
            agent.target.biases[-1].copy_(self.head_values.view(-1, 1, 1))
        for seen in (self.heads, self.logps, self.q_grads):
            seen.clear()
        agent.update(lambda n: batch)
        grad = self.q_grads[0]  # the first critic call with grad is the critic step (the second, the actor's)
        n = grad.numel()
        assert grad.shape == (agent.spec.num_qs, B) and n & (n - 1) == 0
        assert torch.equal(grad, grad[:1].expand_as(grad))  # one target for all heads of the online critic
        return -grad[0] * (n / 2)


def _agent(**spec) -> DroQ:
    return DroQ(OBS, ACT, DroQSpec(**SMALL, **spec), seed=0)


def test_a_terminated_transitions_target_is_exactly_its_reward():
    agent = _agent(num_qs=4, num_min_qs=2, gamma=0.9, init_temperature=0.5)
    probe = Probe(agent, torch.tensor([1e3, 2e3, 3e3, 4e3]))  # a leaked bootstrap term would be huge
    batch = _batch()
    y = probe.update(batch)
    term = TERMINATED.bool()
    assert torch.equal(y[term], batch["reward"][term])
    assert ((y[~term] - batch["reward"][~term]).abs() > 500).all()  # the others do bootstrap


@pytest.mark.parametrize("num_min_qs", [1, 2, 4])
def test_target_takes_the_min_over_a_random_subset_of_target_heads(num_min_qs):
    values = torch.tensor([0.0, 10.0, 20.0, 30.0])
    gamma = 0.9
    agent = _agent(num_qs=4, num_min_qs=num_min_qs, gamma=gamma, init_temperature=0.5)
    probe = Probe(agent, values)
    live = ~TERMINATED.bool()
    used_mins, subsets = [], set()
    for k in range(30):
        batch = _batch(seed=k)
        alpha = agent.alpha  # the temperature the update starts with (it changes after the critic step)
        y = probe.update(batch)
        # one target evaluation; two actor draws: a' ~ pi(s') for the target (first), then the actor step's
        assert len(probe.heads) == 1 and len(probe.logps) == 2
        heads = probe.heads[0]
        if num_min_qs == 4:
            assert heads is None  # all heads: no subset drawn
            chosen = values
        else:
            assert len(heads) == num_min_qs == len(set(heads.tolist())) and 0 <= heads.min() and heads.max() < 4
            subsets.add(tuple(sorted(heads.tolist())))
            chosen = values[heads]
        logp = probe.logps[0].double()
        expected = batch["reward"].double() + gamma * (chosen.min().double() - alpha * logp)
        torch.testing.assert_close(y[live].double(), expected[live], rtol=1e-6, atol=1e-5)
        # The same from y alone, without the recorded subset: which head value was the min?
        implied = (y[live].double() - batch["reward"][live].double()) / gamma + alpha * logp[live]
        nearest = values[(implied[:, None] - values.double()).abs().argmin(1)]
        assert (implied - nearest).abs().max() < 1e-3 and len(set(nearest.tolist())) == 1
        used_mins.append(float(nearest[0]))
    if num_min_qs == 4:
        assert set(used_mins) == {0.0}
    elif num_min_qs == 2:  # the largest head is never the min of two; the others each are at times
        assert set(used_mins) == {0.0, 10.0, 20.0} and len(subsets) > 3
    else:  # one head: its own value, any of them
        assert set(used_mins) == {0.0, 10.0, 20.0, 30.0}


def test_the_entropy_term_uses_the_temperature_and_next_log_prob():
    """Target heads all 0: the bootstrap is -alpha * log pi(a'|s') alone, so y - r = -gamma * alpha * log pi."""
    gamma = 0.5
    for temp in (0.05, 2.0):
        agent = _agent(num_qs=2, num_min_qs=2, gamma=gamma, init_temperature=temp)
        probe = Probe(agent, torch.zeros(2))
        batch = _batch(seed=3)
        y = probe.update(batch)
        logp = probe.logps[0]
        live = ~TERMINATED.bool()
        torch.testing.assert_close(y[live] - batch["reward"][live], -gamma * temp * logp[live], rtol=1e-5, atol=1e-6)
        assert (logp[live].abs() > 0.1).all()  # the term is not negligible: the check can fail


def test_one_soft_update_is_tau_online_plus_one_minus_tau_old_target():
    tau = 0.25
    agent = _agent(num_qs=3, num_min_qs=2, tau=tau, critic_lr=1e-2)
    g = torch.Generator().manual_seed(7)
    with torch.no_grad():  # start the target away from the online critic (they are equal after __init__)
        for p in agent.target.parameters():
            p.add_(torch.randn(p.shape, generator=g) * 0.1)
    old_target = copy.deepcopy(agent.target.state_dict())
    old_critic = copy.deepcopy(agent.critic.state_dict())
    agent.update(lambda n: _batch())
    critic, target = agent.critic.state_dict(), agent.target.state_dict()
    assert critic.keys() == target.keys() and len(critic) == 2 * 3 + 2 * 2  # weights, biases, LayerNorm gains/shifts
    moved = 0.0
    for name in critic:
        expected = tau * critic[name].double() + (1 - tau) * old_target[name].double()
        torch.testing.assert_close(target[name].double(), expected, rtol=0, atol=1e-6, msg=name)
        # with the critic before its step instead, the soft update would be off by tau * the step
        moved = max(moved, float((tau * (critic[name] - old_critic[name])).abs().max()))
    assert moved > 1e-3  # so the check above tells the post-step critic from the pre-step one
    assert not any(torch.equal(target[k], old_target[k]) for k in target if "weights" in k)


def test_target_network_is_frozen_and_soft_updates_only():
    """No gradient reaches the target: with tau tiny it barely moves although the critic moves a lot."""
    tau = 1e-4
    agent = _agent(tau=tau, critic_lr=1e-2)
    assert not any(p.requires_grad for p in agent.target.parameters())
    before_t = copy.deepcopy(agent.target.state_dict())
    before_c = copy.deepcopy(agent.critic.state_dict())
    agent.update(lambda n: _batch())
    for name, p in agent.target.state_dict().items():
        step = agent.critic.state_dict()[name] - before_c[name]
        assert (p - before_t[name]).abs().max() <= tau * step.abs().max() * (1 + 1e-3) + 1e-7
