"""A killed collection job resumes with its transitions and its episode counts (shipped base, real MuJoCo)."""

from __future__ import annotations

import pytest
import torch

from conftest import SPECS
from hilma.compile import compile_experiment
from hilma.learn.replay import ReplayBuffer
from hilma.run.context import JobContext
from hilma.run.jobs.navload import PRIOR_FILE, run_collect_job
from hilma.store import ArtifactStore, pretrained_dir, read_result
from hilma.spec.catalog import load_experiment
from hilma.storage import atomic_torch_save, load_checkpoint

TRANSITIONS = 64


def _collect_context(root, *overrides: str) -> JobContext:
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [
        f"stages.collect.transitions={TRANSITIONS}", "stages.collect.domain=train", *overrides])
    job = compile_experiment(exp, suites).job("collect")
    store = ArtifactStore(root)
    base = read_result(pretrained_dir("navload_base"))  # the shipped base, whatever the spec's base is now, found by hash
    assert base is not None
    return JobContext(job=job, dir=store.job_dir(job.hash), inputs={"base_planner": base}, run=None)


def _half_buffer(obs_dim: int = 20, act_dim: int = 17) -> ReplayBuffer:
    g = torch.Generator().manual_seed(0)
    buf = ReplayBuffer(TRANSITIONS, obs_dim, act_dim)
    n = TRANSITIONS // 2
    buf.add(torch.rand(n, obs_dim, generator=g), torch.rand(n, act_dim, generator=g), torch.rand(n, generator=g),
            torch.rand(n, obs_dim, generator=g), torch.zeros(n))
    return buf


@pytest.mark.parametrize("with_counts", [True, False])
def test_a_resumed_collection_keeps_its_transitions_and_counts(tmp_path, with_counts):
    ctx = _collect_context(tmp_path)
    before = _half_buffer()
    state = before.state_dict()
    if with_counts:  # as the job checkpoints now; counts far above what 32 more transitions could add
        state = {"buffer": state, "counts": torch.tensor([1000, 500, 7])}
    atomic_torch_save(state, ctx.checkpoint_dir / "collect.pt")
    result = run_collect_job(ctx)
    assert result["transitions"] == TRANSITIONS
    prior = load_checkpoint(ctx.dir / PRIOR_FILE)
    assert torch.equal(prior["obs"][: TRANSITIONS // 2], before.obs[: TRANSITIONS // 2])  # nothing lost
    assert not torch.equal(prior["obs"][TRANSITIONS // 2:], torch.zeros_like(prior["obs"][TRANSITIONS // 2:]))
    if with_counts:
        assert result["episodes"] >= 1000 and result["episode_successes"] >= 500 and result["episode_falls"] >= 7
    else:  # a checkpoint from before the counts were kept: its transitions still resume
        assert result["episodes"] < 1000
    saved = load_checkpoint(ctx.checkpoint_dir / "collect.pt")
    assert [int(x) for x in saved["counts"]] == [result["episodes"], result["episode_successes"],
                                                 result["episode_falls"]]


def test_the_collection_rolls_out_the_stage_s_envs(tmp_path):
    """CollectStage.num_envs (default 8, the shipped prior data's) is the env count the job steps."""
    assert _collect_context(tmp_path / "a").job.spec.stage.num_envs == 8
    ctx = _collect_context(tmp_path / "b", "stages.collect.num_envs=3")
    result = run_collect_job(ctx)
    assert result["num_envs"] == 3 and result["transitions"] == TRANSITIONS
