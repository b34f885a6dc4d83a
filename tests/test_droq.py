"""Off-policy learners: replay buffer, RLPD batch mixing, batched Q ensemble, DroQ resume and a tiny learning task."""

from __future__ import annotations

import math

import pytest
import torch

from hilma.learn.droq import DroQ
from hilma.learn.networks import QEnsemble, TanhGaussianActor, dropout_mask
from hilma.learn.replay import ReplayBuffer
from hilma.learn.rlpd import mixed_sampler
from hilma.spec.algorithm import DroQSpec, RLPDSpec

torch.set_num_threads(1)

SMALL = dict(actor_hidden=(32, 32), actor_activations=("relu", "tanh"), critic_hidden=(32, 32), batch_size=64)


def _filled(capacity, n, reward, obs_dim=3, act_dim=2):
    buf = ReplayBuffer(capacity, obs_dim, act_dim)
    buf.add(torch.randn(n, obs_dim), torch.rand(n, act_dim), torch.full((n,), reward), torch.randn(n, obs_dim),
            torch.zeros(n))
    return buf


def _save_load(obj, tmp_path):
    torch.save(obj, tmp_path / "state.pt")
    return torch.load(tmp_path / "state.pt", weights_only=True)


def test_mixed_sampler_ratio_is_exact_and_falls_back():
    offline, online = _filled(1000, 1000, 1.0), _filled(1000, 500, 2.0)
    g = torch.Generator().manual_seed(0)
    batch = mixed_sampler(offline, online, 0.7, g)(256)
    assert batch["obs"].shape == (256, 3) and batch["action"].shape == (256, 2)
    assert (batch["reward"] == 1.0).sum() == 179 and (batch["reward"] == 2.0).sum() == 77
    young = _filled(1000, 5, 2.0)  # fewer online rows than its share: it gives what it has
    assert (mixed_sampler(offline, young, 0.7, g)(256)["reward"] == 2.0).sum() == 5
    empty = ReplayBuffer(10, 3, 2)
    assert (mixed_sampler(offline, empty, 0.7, g)(256)["reward"] == 1.0).all()
    assert (mixed_sampler(empty, online, 0.7, g)(256)["reward"] == 2.0).all()
    with pytest.raises(ValueError):
        mixed_sampler(empty, empty, 0.7, g)(8)


def test_replay_wraparound_save_load_and_resume(tmp_path):
    buf = ReplayBuffer(5, 1, 1)
    for i in range(7):  # single transitions; rows 0 and 1 get overwritten by 5 and 6
        buf.add([i], [i], i, [i + 1], i % 2)
    assert len(buf) == 5 and buf.ptr == 2
    assert buf.reward.tolist() == [5, 6, 2, 3, 4] and buf.terminated.tolist() == [1, 0, 0, 1, 0]
    buf.add(torch.tensor([[7.0], [8.0], [9.0], [10.0]]), torch.zeros(4, 1), torch.tensor([7.0, 8, 9, 10]),
            torch.zeros(4, 1), torch.zeros(4))  # a batch across the end
    assert buf.reward.tolist() == [10, 6, 7, 8, 9] and buf.ptr == 1

    part = ReplayBuffer(100, 1, 1)
    part.add(torch.arange(3.0)[:, None], torch.zeros(3, 1), torch.arange(3.0), torch.zeros(3, 1), torch.zeros(3))
    assert part.state_dict()["obs"].shape == (3, 1)  # only the filled part is stored

    restored = ReplayBuffer(5, 1, 1)
    restored.load_state_dict(_save_load(buf.state_dict(), tmp_path))
    assert len(restored) == 5 and restored.ptr == 1 and restored.reward.tolist() == [10, 6, 7, 8, 9]
    restored.add([11], [0], 11, [0], 0)  # resumes after the restored pointer
    assert restored.reward.tolist() == [10, 11, 7, 8, 9] and restored.ptr == 2
    g = torch.Generator().manual_seed(0)
    assert set(restored.sample(200, g)["reward"].tolist()) == {10.0, 11.0, 7.0, 8.0, 9.0}


def test_q_ensemble_heads_are_independent():
    torch.manual_seed(0)
    q = QEnsemble(4, 2, hidden=(16, 8), num_qs=3, dropout=0.01)
    obs, act = torch.randn(10, 4), torch.randn(10, 2)
    out = q(obs, act)
    assert out.shape == (3, 10)
    assert not torch.allclose(q.weights[0][0], q.weights[0][1])  # independent init per head
    assert (out[0] - out[1]).abs().max() > 1e-3 and (out[1] - out[2]).abs().max() > 1e-3
    assert q(obs, act, heads=torch.tensor([2, 0])).shape == (2, 10)
    bound = 1 / math.sqrt(6)  # nn.Linear's init bound for fan_in = 4 + 2
    assert q.weights[0].abs().max() <= bound and q.weights[0].abs().max() > 0.8 * bound
    q.eval()  # no dropout: heads subset equals the matching rows of the full ensemble
    assert torch.allclose(q(obs, act, heads=torch.tensor([2, 0])), q(obs, act)[[2, 0]], atol=1e-6)


def test_dropout_mask_and_actor_log_prob():
    g = torch.Generator().manual_seed(0)
    m = dropout_mask(torch.Size((4, 256, 256)), 0.01, g)
    assert torch.allclose(m.unique(), torch.tensor([0.0, 1 / 0.99]))
    assert abs((m == 0).float().mean().item() - 0.01) < 0.001
    assert torch.equal(dropout_mask((3, 7), 0.3, torch.Generator().manual_seed(1)),
                       dropout_mask((3, 7), 0.3, torch.Generator().manual_seed(1)))

    torch.manual_seed(0)
    actor = TanhGaussianActor(3, 2, hidden=(16, 16))
    obs = torch.randn(64, 3)
    act, logp = actor.sample(obs, g)
    assert act.shape == (64, 2) and logp.shape == (64,) and act.abs().max() <= 1.0
    mean, log_std = actor(obs)
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()), [torch.distributions.TanhTransform()])
    assert torch.allclose(dist.log_prob(act.double().clamp(-1 + 1e-7, 1 - 1e-7).float()).sum(-1), logp, atol=2e-2)
    assert torch.equal(actor.deterministic(obs), torch.tanh(mean))


def _fill_random(buf, n, obs_dim, act_dim, seed):
    g = torch.Generator().manual_seed(seed)
    buf.add(torch.randn(n, obs_dim, generator=g), torch.rand(n, act_dim, generator=g) * 2 - 1,
            torch.randn(n, generator=g), torch.randn(n, obs_dim, generator=g), torch.zeros(n))


def test_droq_state_dict_round_trip_resumes_exactly(tmp_path):
    spec = DroQSpec(**SMALL, utd_ratio=3)
    buf = ReplayBuffer(500, 5, 3)
    _fill_random(buf, 500, 5, 3, seed=0)
    agent = DroQ(5, 3, spec, seed=0)
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        agent.update(lambda n: buf.sample(n, g))
    state = _save_load(agent.state_dict(), tmp_path)
    g_state = g.get_state()
    obs = torch.randn(8, 5)

    other = DroQ(5, 3, spec, seed=123)
    assert not torch.equal(other.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    other.load_state_dict(state)
    assert torch.equal(other.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    assert torch.equal(other.act(obs), agent.act(obs))  # RNG state restored too
    g2 = torch.Generator()
    g2.set_state(g_state)
    a = agent.update(lambda n: buf.sample(n, g))
    b = other.update(lambda n: buf.sample(n, g2))
    assert a == b  # the next update is bit-identical (dropout, noise, optimizer moments)


def test_rlpd_updates_on_mixed_data_and_resumes(tmp_path):
    offline, online = ReplayBuffer(200, 4, 2), ReplayBuffer(100, 4, 2)
    _fill_random(offline, 200, 4, 2, seed=1)
    spec = RLPDSpec(**SMALL, utd_ratio=2, num_qs=4, num_min_qs=2, buffer_size=100)
    agent = DroQ(4, 2, spec, seed=0)
    sample = mixed_sampler(offline, online, spec.offline_ratio, torch.Generator().manual_seed(0))
    assert len(sample(64)["reward"]) == 64  # online still empty: all offline
    _fill_random(online, 30, 4, 2, seed=2)
    info = agent.update(sample)
    assert all(math.isfinite(v) for v in info.values())
    other = DroQ(4, 2, spec, seed=5)
    other.load_state_dict(_save_load(agent.state_dict(), tmp_path))
    g1, g2 = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    assert agent.update(mixed_sampler(offline, online, 0.7, g1)) == other.update(mixed_sampler(offline, online, 0.7, g2))


class PointEnv:
    """1-D point: obs = position in [-1, 1], action = velocity (x += 0.25 a), reward -|x|, 10-step episodes."""

    def __init__(self, seed):
        self.g = torch.Generator().manual_seed(seed)

    def reset(self):
        self.x, self.t = torch.rand(1, generator=self.g) * 2 - 1, 0
        return self.x.clone()

    def step(self, a):
        self.x = (self.x + 0.25 * a.clamp(-1, 1)).clamp(-1, 1)
        self.t += 1
        return self.x.clone(), -self.x.abs().item(), self.t >= 10  # a time-out, never a termination


def _mean_return(policy, episodes=20, seed=99):
    env, total = PointEnv(seed), 0.0
    for _ in range(episodes):
        obs, done = env.reset(), False
        while not done:
            obs, r, done = env.step(policy(obs))
            total += r
    return total / episodes


def test_droq_learns_a_tiny_continuous_task():
    spec = DroQSpec(**SMALL, utd_ratio=2, gamma=0.9, actor_lr=1e-3, critic_lr=1e-3, temperature_lr=1e-3)
    agent, env, buf = DroQ(1, 1, spec, seed=0), PointEnv(seed=0), ReplayBuffer(1000, 1, 1)
    g = torch.Generator().manual_seed(0)
    obs = env.reset()
    for step in range(400):
        act = torch.rand(1, generator=g) * 2 - 1 if step < 100 else agent.act(obs)
        next_obs, r, done = env.step(act)
        buf.add(obs, act, r, next_obs, 0.0)
        obs = env.reset() if done else next_obs
        if step >= 100:
            agent.update(lambda n: buf.sample(n, g))
    rand_g = torch.Generator().manual_seed(1)
    random_return = _mean_return(lambda o: torch.rand(1, generator=rand_g) * 2 - 1)
    learned = _mean_return(lambda o: agent.act(o, deterministic=True))
    assert learned > random_return / 2, (learned, random_return)  # ~-0.9 vs ~-5.3 over seeds 0-7


def test_pipelined_planner_training_equals_in_process(tmp_path):
    """With two cores the env steps in a child process during the update; the trained planner is identical."""
    from conftest import SPECS
    from hilma.compile import compile_experiment
    from hilma.run.context import JobContext
    from hilma.run.jobs.navload import PLANNER_FILE, run_planner_job
    from hilma.store import ArtifactStore
    from hilma.spec.catalog import load_experiment
    from hilma.storage import load_checkpoint

    sets = ["budget.num_envs=2", "budget.env_steps=24", "algorithm.warmup_steps=8", "algorithm.batch_size=16",
            "algorithm.utd_ratio=2"]
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [f"stages.base_planner.{s}" for s in sets])
    graph = compile_experiment(exp, suites, smoke=False)
    job = graph.job("base_planner")
    controller = ArtifactStore(tmp_path / "art").result(graph.job("controller").hash)  # pretrained:go1_trot
    assert controller is not None
    out = {}
    for cpus in (1, 2):
        ctx = JobContext(job=job, dir=tmp_path / str(cpus), inputs={"controller": controller}, run=None,
                         num_cpus=cpus)
        out[cpus] = (run_planner_job(ctx), load_checkpoint(ctx.dir / PLANNER_FILE)["actor_state_dict"])
    assert out[1][0]["planner_steps"] == out[2][0]["planner_steps"] == 24
    assert out[1][0]["episodes"] == out[2][0]["episodes"]
    for k, v in out[1][1].items():
        assert torch.equal(v, out[2][1][k]), k


def test_actor_steps_per_update_takes_that_many_actor_and_temperature_steps():
    buf = ReplayBuffer(500, 5, 3)
    _fill_random(buf, 500, 5, 3, seed=0)
    g = torch.Generator().manual_seed(0)
    steps = {}
    for k in (1, 3):
        agent = DroQ(5, 3, DroQSpec(**SMALL, utd_ratio=4, actor_steps_per_update=k), seed=0)
        for _ in range(2):
            agent.update(lambda n: buf.sample(n, g))
        actor_step = [int(st["step"]) for st in agent.actor_opt.state.values()]
        steps[k] = (set(actor_step), int(agent.temp_opt.state[agent.log_alpha]["step"]))
    assert steps == {1: ({2}, 2), 3: ({6}, 6)}
    assert "actor_steps_per_update" not in DroQSpec().model_dump()  # the default keeps earlier hashes
    with pytest.raises(ValueError, match="actor_steps_per_update"):
        DroQSpec(utd_ratio=2, actor_steps_per_update=3)


def test_rlpd_prior_updates_run_before_the_first_online_step(tmp_path):
    """prior_updates: that many updates on the prior data alone, then the online steps; 0 (the paper) is off."""
    from conftest import SPECS
    from hilma.compile import compile_experiment
    from hilma.run.context import JobContext
    from hilma.run.jobs.navload import PRIOR_FILE, run_planner_job
    from hilma.store import ArtifactStore, JobResult, pretrained_dir, read_result
    from hilma.spec.catalog import load_experiment
    from hilma.storage import atomic_torch_save, load_checkpoint

    prior = ReplayBuffer(64, 20, 17)
    _fill_random(prior, 64, 20, 17, seed=3)
    atomic_torch_save(prior.state_dict(), tmp_path / "collect" / PRIOR_FILE)
    sets = ["budget.env_steps=3", "algorithm.online_steps=3", "algorithm.batch_size=16", "algorithm.utd_ratio=2",
            "budget.checkpoint_every=1"]
    updates = {}
    for n in (0, 5):
        exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [f"stages.rlpd_planner.{s}" for s in sets]
                                      + [f"stages.rlpd_planner.algorithm.prior_updates={n}"])
        job = compile_experiment(exp, suites, smoke=False).job("rlpd_planner")
        controller = ArtifactStore(tmp_path / "art").result(
            compile_experiment(exp, suites, smoke=False).job("controller").hash)  # pretrained:go1_trot
        ctx = JobContext(job=job, dir=tmp_path / f"p{n}", run=None, num_cpus=1,
                         inputs={"controller": controller, "base_planner": read_result(pretrained_dir("navload_base")),
                                 "collect": JobResult(job="collect", kind="collect", hash="-", status="completed",
                                                      dir=str(tmp_path / "collect"))})
        assert run_planner_job(ctx)["planner_steps"] == 3
        updates[n] = int(load_checkpoint(ctx.checkpoint_dir / "planner.pt")["agent"]["num_updates"])
    assert updates == {0: 2, 5: 7}  # one update per online step once it holds a transition
    run_planner_job(ctx)  # the same job again resumes from its checkpoint: no second round of prior updates
    assert int(load_checkpoint(ctx.checkpoint_dir / "planner.pt")["agent"]["num_updates"]) == 7
    assert "prior_updates" not in RLPDSpec().model_dump()  # the default keeps earlier hashes


def test_collection_exploration_noise_is_the_stages_std():
    import numpy as np

    from hilma.run.jobs.navload import with_exploration

    actions = np.array([[0.5, -0.99, 0.0], [1.0, -1.0, 0.25]], dtype=np.float32)
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    same = with_exploration(actions, 0.0, rng)
    assert same.dtype == np.float32 and np.array_equal(same, actions)
    assert rng.bit_generator.state == state  # std 0 draws nothing: the collection RNG stream is untouched
    noisy = with_exploration(actions, 0.1, rng)
    assert noisy.dtype == np.float32 and not np.array_equal(noisy, actions)
    assert noisy.min() >= -1 and noisy.max() <= 1
    assert 0.01 < np.abs(noisy - actions)[:, 2].mean() < 0.3  # an unclipped column moved by ~std


def test_bc_weight_pulls_the_policy_towards_the_batch_actions():
    """Data whose actions are all 0.5, with one reward for all: only the BC term prefers an action."""
    buf = ReplayBuffer(500, 5, 3)
    g = torch.Generator().manual_seed(0)
    buf.add(torch.randn(500, 5, generator=g), torch.full((500, 3), 0.5), torch.ones(500),
            torch.randn(500, 5, generator=g), torch.zeros(500))
    obs = torch.randn(64, 5, generator=g)
    gap = {}
    for w in (0.0, 5.0):
        agent = DroQ(5, 3, DroQSpec(**SMALL, utd_ratio=1, bc_weight=w), seed=0)
        sample_gen = torch.Generator().manual_seed(1)
        for _ in range(150):
            agent.update(lambda n: buf.sample(n, sample_gen))
        gap[w] = float((agent.act(obs, deterministic=True) - 0.5).abs().mean())
    assert gap[5.0] < 0.1 < gap[0.0]
    assert "bc_weight" not in DroQSpec().model_dump()  # the default keeps earlier hashes


def test_rlpd_init_actor_starts_from_the_named_planners_actor(tmp_path):
    """init_actor: base_planner (the shipped spec's) loads the base's final actor before the first update (with a
    negligible learning rate the job's actor is still the base's after its steps); without it (null) the actor is a
    fresh one. The field names a stage the job then needs, and at its default it leaves earlier hashes alone."""
    from conftest import SPECS
    from hilma.compile import compile_experiment
    from hilma.learn.planner_policy import PLANNER_FILE
    from hilma.run.context import JobContext
    from hilma.run.jobs.navload import PRIOR_FILE, run_planner_job
    from hilma.store import ArtifactStore, JobResult, pretrained_dir, read_result
    from hilma.spec.catalog import load_experiment
    from hilma.storage import atomic_torch_save, load_checkpoint

    prior = ReplayBuffer(64, 20, 17)
    _fill_random(prior, 64, 20, 17, seed=3)
    atomic_torch_save(prior.state_dict(), tmp_path / "collect" / PRIOR_FILE)
    base = read_result(pretrained_dir("navload_base"))
    base_actor = load_checkpoint(base.path / PLANNER_FILE)["actor_state_dict"]
    sets = ["budget.env_steps=2", "algorithm.online_steps=2", "algorithm.batch_size=16", "algorithm.utd_ratio=1",
            "budget.checkpoint_every=1", "algorithm.actor_lr=1e-12"]
    gaps = {}
    for init in (None, "base_planner"):
        extra = [f"stages.rlpd_planner.init_actor={init or 'null'}"]
        exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [f"stages.rlpd_planner.{s}" for s in sets] + extra)
        graph = compile_experiment(exp, suites, smoke=False)
        job = graph.job("rlpd_planner")
        assert ("base_planner" in job.needs) == (init is not None)
        controller = ArtifactStore(tmp_path / "art").result(graph.job("controller").hash)  # pretrained:go1_trot
        ctx = JobContext(job=job, dir=tmp_path / f"init_{init}", run=None, num_cpus=1,
                         inputs={"controller": controller, "base_planner": base, "collect": JobResult(
                             job="collect", kind="collect", hash="-", status="completed", dir=str(tmp_path / "collect"))})
        run_planner_job(ctx)
        actor = load_checkpoint(ctx.dir / PLANNER_FILE)["actor_state_dict"]
        gaps[init] = max(float((actor[k] - base_actor[k]).abs().max()) for k in base_actor)
    assert gaps["base_planner"] < 1e-6 < 0.01 < gaps[None], gaps
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", ["stages.rlpd_planner.init_actor=null"])
    assert "init_actor" not in exp.stage("rlpd_planner").model_dump()
