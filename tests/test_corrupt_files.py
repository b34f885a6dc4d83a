"""Damaged files a job reads back: a checkpoint falls back to the previous one, then to a fresh start (the bad
files kept aside); an unreadable result.json reruns its job; unreadable prior data is one line."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import hilma
from hilma.compile.graph import Job
from hilma.errors import HilmaUserError
from hilma.learn.replay import ReplayBuffer
from hilma.run.jobs.navload import load_prior_data
from hilma.run.scheduler import plan
from hilma.store import ArtifactStore, JobResult
from hilma.storage import atomic_torch_save, load_latest_checkpoint, previous_path


def _truncate(path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _save_twice(path):
    atomic_torch_save({"step": 1, "x": torch.arange(1000)}, path)
    atomic_torch_save({"step": 2, "x": torch.arange(1000)}, path)


def test_save_keeps_the_previous_checkpoint(tmp_path):
    path = tmp_path / "ckpt" / "ppo.pt"
    atomic_torch_save({"step": 1}, path)
    assert not previous_path(path).exists()  # nothing to keep on the first write
    atomic_torch_save({"step": 2}, path)
    atomic_torch_save({"step": 3}, path)
    assert torch.load(path)["step"] == 3 and torch.load(previous_path(path))["step"] == 2
    assert sorted(p.name for p in path.parent.iterdir()) == ["ppo.pt", "ppo.pt.prev"]  # no temporary files left


def test_truncated_checkpoint_resumes_from_the_previous_one(tmp_path):
    path = tmp_path / "planner.pt"
    _save_twice(path)
    _truncate(path)
    said = []
    state = load_latest_checkpoint(path, said.append)
    assert state["step"] == 1
    assert len(said) == 1 and said[0].startswith(f"{path}: unreadable checkpoint (")
    assert said[0].endswith("resumed from the previous one (planner.pt.prev)")
    corrupt = list(tmp_path.glob("planner.pt.corrupt-*"))
    assert len(corrupt) == 1 and corrupt[0].stat().st_size > 0  # kept aside, not deleted
    assert torch.load(path)["step"] == 1 and torch.load(previous_path(path))["step"] == 1
    atomic_torch_save({"step": 3}, path)  # the job goes on: the next save rotates as usual
    assert torch.load(previous_path(path))["step"] == 1
    assert load_latest_checkpoint(path, said.append)["step"] == 3 and len(said) == 1


def test_both_checkpoints_bad_starts_from_scratch_keeping_them(tmp_path):
    path = tmp_path / "stand.pt"
    _save_twice(path)
    _truncate(path)
    previous_path(path).write_bytes(b"")  # a zero-length file, as a full disk leaves
    (tmp_path / "progress.json").write_text("{}")
    said = []
    assert load_latest_checkpoint(path, said.append) is None
    assert len(said) == 1 and said[0].startswith(f"{path}: no readable checkpoint (stand.pt (")
    assert said[0].endswith("starting from scratch")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names[0] == "progress.json" and len(names) == 3  # everything else is still there
    assert names[1].startswith("stand.pt.corrupt-") and names[2].startswith("stand.pt.prev.corrupt-")


def test_missing_latest_uses_the_previous_and_none_is_none(tmp_path):
    path = tmp_path / "collect.pt"
    said = []
    assert load_latest_checkpoint(path, said.append) is None and said == []
    _save_twice(path)
    path.unlink()
    assert load_latest_checkpoint(path, said.append)["step"] == 1 and len(said) == 1 and path.exists()


def test_controller_runner_checkpoints_rotate(tmp_path):
    from hilma.learn.ppo import HilmaOnPolicyRunner, load_latest_checkpoint as latest_ppo, train_config
    from hilma.spec.algorithm import PPOSpec
    from test_controller_env import make_env

    cfg = train_config(PPOSpec(num_steps_per_env=4), checkpoint_every=1000, privileged_critic=True)
    runner = HilmaOnPolicyRunner(make_env(num_envs=2), cfg, log_dir=None, device="cpu")
    runner.save(str(tmp_path / "model_0.pt"))  # where rsl-rl saves after iteration 0
    runner.current_learning_iteration = 7
    runner.save(str(tmp_path / "model_7.pt"))
    _truncate(tmp_path / "model_7.pt", 0.9)
    lines = []
    path, state = latest_ppo(tmp_path, lines.append)
    runner.load_state(state)
    assert path.name == "model_0.pt" and runner.current_learning_iteration == 1  # iterations done
    assert len(lines) == 1 and "model_7.pt" in lines[0] and list(tmp_path.glob("model_7.pt.corrupt-*"))


# ---------------------------------------------------------------- result.json


def _job(name="stand", h="abc123"):
    return Job(name, "stand", (), {"stage": {}}, h)


@pytest.mark.parametrize("text", ['{"status": "compl', "[1, 2]", "\udcff"])
def test_unreadable_result_is_set_aside_and_the_job_runs_again(tmp_path, text):
    store = ArtifactStore(tmp_path)
    result = store.job_dir("abc123") / "result.json"
    result.parent.mkdir(parents=True)
    result.write_bytes(text.encode("utf-8", "surrogateescape"))
    assert store.result("abc123") is None and store.status("abc123") == "pending"  # no crash on a list
    moved = store.set_aside_unreadable_result("abc123")
    assert moved.name.startswith("result.json.corrupt-") and not result.exists()
    assert plan([_job()], store)[1] == [_job()]  # to run
    store.write_result(JobResult(status="completed", hash="abc123", job="stand", kind="stand"))
    assert store.set_aside_unreadable_result("abc123") is None  # a readable one stays


@pytest.mark.slow  # run by .ci/run after the default tests
@pytest.mark.timeout(600)
def test_corrupt_result_and_checkpoint_of_a_real_job(tmp_path, write):
    spec = write("s.yaml", "name: s\nstages:\n  - {name: stand, kind: stand, duration_s: 1.0, num_envs: 2}\n")
    art = tmp_path / "art"
    out = hilma("run", spec, "--artifacts", art)
    assert out.returncode == 0, out.stderr[-3000:]
    job_dir = next((art / "jobs").iterdir())
    ckpt = job_dir / "checkpoints" / "stand.pt"
    assert previous_path(ckpt).exists()  # two chunks of 0.5 s: the first is kept
    (job_dir / "result.json").write_text('{"status": "completed", "met')
    _truncate(ckpt)
    out = hilma("run", spec, "--artifacts", art)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    said = [x for x in lines if "result.json" in x and "not readable JSON" in x]
    assert len(said) == 1 and said[0].startswith(f"{job_dir / 'result.json'}: not readable JSON, kept as "
                                                 "result.json.corrupt-")
    assert any(f"{ckpt}: unreadable checkpoint" in x and "resumed from the previous one" in x for x in lines)
    assert "resuming from checkpoint at t = 0.50 s" in out.stdout
    assert json.loads((job_dir / "result.json").read_text())["status"] == "completed"
    assert list(job_dir.glob("result.json.corrupt-*")) and list(ckpt.parent.glob("stand.pt.corrupt-*"))
    assert "Traceback" not in out.stderr


# ---------------------------------------------------------------- prior data given as input


def test_unreadable_prior_data_is_one_line(tmp_path):
    path = tmp_path / "prior_data.pt"
    buf = ReplayBuffer(10, 3, 2)
    buf.add(torch.ones(4, 3), torch.ones(4, 2), torch.ones(4), torch.ones(4, 3), torch.zeros(4))
    atomic_torch_save(buf.state_dict(), path)
    assert int(load_prior_data(path, "collect")["size"]) == 4
    _truncate(path)
    with pytest.raises(HilmaUserError) as err:
        load_prior_data(path, "collect")
    assert err.value.lines == [f"{path}: the prior data of collect stage 'collect' is not readable (a damaged "
                               "file?); run the experiment again with --rerun collect"]
    atomic_torch_save({"obs": torch.ones(2, 3)}, path)
    with pytest.raises(HilmaUserError) as err:
        load_prior_data(path, "collect")
    assert len(err.value.lines) == 1 and "is not a replay buffer (no action, reward" in err.value.lines[0]
