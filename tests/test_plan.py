"""Which jobs a run executes: cached by hash, reruns propagate downstream, inputs of cached jobs are skipped."""

from __future__ import annotations

import pytest

from conftest import SPECS
from hilma.compile import compile_experiment
from hilma.errors import HilmaUserError
from hilma.run.scheduler import plan
from hilma.store import ArtifactStore, JobResult
from hilma.spec.catalog import load_experiment


@pytest.fixture
def jobs():
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml")
    return compile_experiment(exp, suites).topological()


def _complete(store: ArtifactStore, job) -> None:
    store.write_result(JobResult(status="completed", hash=job.hash, job=job.name, kind=job.kind))


def _names(js):
    return [j.name for j in js]


def test_plan_reuses_and_skips(tmp_path, jobs, monkeypatch):
    monkeypatch.setenv("HILMA_PRETRAINED_ROOT", str(tmp_path / "none"))
    store = ArtifactStore(tmp_path)
    cached, run, skipped = plan(jobs, store)
    assert not cached and _names(run) == _names(jobs) and not skipped
    by = {j.name: j for j in jobs}
    for name in ("controller", "base_planner", "rlpd_planner"):
        _complete(store, by[name])
    cached, run, skipped = plan(jobs, store)
    assert set(cached) == {"controller", "base_planner", "rlpd_planner"}
    assert _names(run) == ["evaluate"] and _names(skipped) == ["collect"]  # only the cached RLPD needs it
    cached, run, skipped = plan(jobs, store, rerun=("collect",))
    assert _names(run) == ["collect", "rlpd_planner", "evaluate"] and set(cached) == {"controller", "base_planner"}
    cached, run, _ = plan(jobs, store, force=True)
    assert not cached and _names(run) == _names(jobs)
    with pytest.raises(HilmaUserError, match="--rerun: no job named nope"):
        plan(jobs, store, rerun=("nope",))


def test_set_aside_keeps_every_replaced_folder(tmp_path, jobs):
    """Two reruns of one job within a second must not collide: each completed folder is kept."""
    store = ArtifactStore(tmp_path)
    job = jobs[0]
    moved = []
    for _ in range(3):
        _complete(store, job)
        moved.append(store.set_aside(job.hash))
    assert len({p.name for p in moved}) == 3 and all(p.is_dir() for p in moved)
    assert not store.job_dir(job.hash).exists()
    store.write_result(JobResult(status="running", hash=job.hash, job=job.name, kind=job.kind))
    assert store.set_aside(job.hash) is None  # a killed job keeps its checkpoints to resume from


def test_plan_only_runs_the_named_job_and_what_it_needs(tmp_path, jobs, monkeypatch):
    monkeypatch.setenv("HILMA_PRETRAINED_ROOT", str(tmp_path / "none"))
    store = ArtifactStore(tmp_path)
    cached, run, skipped = plan(jobs, store, only=("base_planner",))
    assert _names(run) == ["controller", "base_planner"]
    assert _names(skipped) == ["collect", "rlpd_planner", "evaluate"] and not cached
    _complete(store, {j.name: j for j in jobs}["controller"])
    cached, run, _ = plan(jobs, store, only=("collect",))
    assert set(cached) == {"controller"} and _names(run) == ["base_planner", "collect"]
    with pytest.raises(HilmaUserError, match="--only: no job named nope"):
        plan(jobs, store, only=("nope",))
