"""Parking an unfinished job (hilma/run/park.py): its newest readable checkpoint, spec, progress and metric history
go to a parked folder; a job folder with no checkpoint is seeded from it and its new MLflow run gets the history up
to the checkpoint. The slow test does it for real: a `hilma run` killed mid-training is parked, its artifacts root
removed (a new machine), and `hilma run` of the same spec resumes from the parked checkpoint into one run."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest
import torch
from mlflow.tracking import MlflowClient

from conftest import SPECS
from hilma.compile import compile_experiment
from hilma.errors import HilmaUserError
from hilma.run.park import ADOPT_METRICS, adopt_parked_metrics, forget_parked, park, unfinished_jobs, unpark
from hilma.spec.catalog import load_experiment
from hilma.store import ArtifactStore
from hilma.storage import atomic_torch_save
from hilma.tracking import Run, default_tracking_uri
from test_lease import (EVERY_ITERATION, KILL_DRILL, _clean, _hilma_popen, _latest_checkpoint_step, _max_step,
                        kill_hilma_run)


@pytest.fixture
def parked_root(tmp_path, monkeypatch):
    root = tmp_path / "parked"
    monkeypatch.setenv("HILMA_PARKED_ROOT", str(root))
    return root


def _job(root: Path, job_hash: str, steps: int) -> tuple[Path, str]:
    """An unfinished job folder: rsl-rl checkpoints after iterations 1 and 3, a newer one cut short, and an MLflow
    run with `steps` points per key (the iterations logged after the checkpoint too)."""
    d = root / "jobs" / job_hash
    (d / "checkpoints").mkdir(parents=True)
    (d / "spec.json").write_text(json.dumps({"stage": {"name": "controller"}}))
    (d / "progress.json").write_text(json.dumps({"wall_s": 120.0}))
    for it in (1, 3):
        atomic_torch_save({"iter": it + 1, "w": torch.full((2,), float(it))}, d / "checkpoints" / f"model_{it}.pt")
    (d / "checkpoints" / "model_5.pt").write_bytes(b"\x80\x02 cut short")
    uri = default_tracking_uri(root)
    run = Run.create(uri, "park_test", root, "controller", tags={})
    for step in range(steps):
        run.metrics({"Loss/value": 1.0 / (step + 1), "Train/mean_reward": float(step)}, step)
    run.end()
    (d / "mlflow_run.json").write_text(json.dumps({"run_id": run.run_id, "tracking_uri": uri}))
    return d, run.run_id


def test_park_keeps_the_newest_readable_checkpoint_and_the_history(tmp_path, parked_root):
    art = tmp_path / "art"
    _job(art, "aaaa00000000", steps=6)
    store = ArtifactStore(art)
    assert unfinished_jobs(store) == ["aaaa00000000"]
    parked = park(store, "aaaa00000000")
    assert parked.path == parked_root / "aaaa00000000"
    assert parked.checkpoints == ["model_3.pt"]  # model_5.pt does not load: the one before it
    assert sorted(p.name for p in (parked.path / "checkpoints").iterdir()) == ["model_3.pt"]
    assert torch.load(parked.path / "checkpoints" / "model_3.pt", weights_only=True)["iter"] == 4
    history = json.loads((parked.path / "metrics.json").read_text())
    assert [s for s, _ in history["Train/mean_reward"]] == list(range(6))
    assert parked.metric_points == 12 and parked.train_wall_s == 120.0
    assert json.loads((parked.path / "parked.json").read_text())["job"] == "controller"
    assert "model_3.pt, 2 min trained, 12 metric points" in parked.line()

    (art / "jobs" / "aaaa00000000" / "result.json").write_text("{}")
    with pytest.raises(HilmaUserError, match="completed .* ship it"):
        park(store, "aaaa00000000")
    with pytest.raises(HilmaUserError, match=r"no such job .* \(no unfinished jobs\)"):
        park(store, "bbbb00000000")
    assert forget_parked("aaaa00000000") == parked.path and not parked.path.exists()


def test_a_job_without_checkpoints_is_seeded_and_its_run_keeps_the_history_to_the_checkpoint(tmp_path, parked_root):
    _job(tmp_path / "old", "cccc00000000", steps=6)
    park(ArtifactStore(tmp_path / "old"), "cccc00000000")
    said: list[str] = []
    assert ArtifactStore(tmp_path / "new").status("cccc00000000") == "parked (model_3.pt; a run resumes from it)"
    new_dir = tmp_path / "new" / "jobs" / "cccc00000000"
    assert unpark(new_dir, "cccc00000000", said.append)
    assert sorted(p.name for p in (new_dir / "checkpoints").iterdir()) == ["model_3.pt"]
    assert json.loads((new_dir / "progress.json").read_text()) == {"wall_s": 120.0}
    assert said[0].startswith(f"resuming from its parked copy {parked_root / 'cccc00000000'} (model_3.pt; parked ")
    assert not unpark(new_dir, "cccc00000000", said.append)  # a folder with a checkpoint of its own keeps it

    uri = default_tracking_uri(tmp_path / "new")
    run = Run.create(uri, "park_test", tmp_path / "new", "controller", tags={})
    adopt_parked_metrics(run, new_dir, said.append)
    assert said[-1] == f"its MLflow run {run.run_id} has the parked copy's 12 metric points"
    assert not (new_dir / ADOPT_METRICS).exists()
    run.resumed_at(3)  # the checkpoint holds iterations 0..3: what the parked history has past them goes
    run.metric("Loss/value", 0.0, 4)
    run.end()
    c = MlflowClient(uri)
    assert sorted(m.step for m in c.get_metric_history(run.run_id, "Loss/value")) == [0, 1, 2, 3, 4]
    assert sorted(m.step for m in c.get_metric_history(run.run_id, "Train/mean_reward")) == [0, 1, 2, 3]


@pytest.mark.slow  # run by .ci/run after the default tests
def test_a_parked_job_resumes_on_a_new_machine_into_one_mlflow_run(tmp_path, parked_root):
    spec = SPECS / "controller" / "go1_trot.yaml"
    exp, suites = load_experiment(spec, [a for a in KILL_DRILL if a != "--set"])
    h = compile_experiment(exp, suites).job("controller").hash
    art = tmp_path / "art"
    job_dir, db = art / "jobs" / h, art / "mlflow.db"
    proc = _hilma_popen("run", spec, *KILL_DRILL, "--artifacts", art, start_new_session=True)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and _latest_checkpoint_step(job_dir / "checkpoints") < 5:
            time.sleep(0.05)
    finally:
        _, killed_output = kill_hilma_run(proc, job_dir)
    assert not (job_dir / "result.json").exists(), killed_output[-3000:]
    ck = _latest_checkpoint_step(job_dir / "checkpoints")
    assert 5 <= ck < 29 and _max_step(db, "Loss/value") >= ck

    parked = _hilma_popen("park", "--artifacts", art)
    out = parked.communicate(timeout=120)[0]
    assert parked.returncode == 0, out
    assert f"parked controller ({h}) in {parked_root / h}: model_{ck}.pt" in out
    shutil.rmtree(art)  # a new machine: no job folder, no MLflow store

    again = _hilma_popen("run", spec, *KILL_DRILL, "--artifacts", art)
    out = again.communicate(timeout=500)[0]
    assert again.returncode == 0, out[-3000:]
    lines = _clean(out)
    assert any(ln.startswith(f"[controller] resuming from its parked copy {parked_root / h} (model_{ck}.pt;")
               for ln in lines), out[-3000:]
    assert f"[controller] resuming from model_{ck}.pt at iteration {ck + 1}" in lines, out[-3000:]
    uri = default_tracking_uri(art)
    run_id = json.loads((job_dir / "result.json").read_text())["mlflow_run_id"]
    c = MlflowClient(uri)
    for key in EVERY_ITERATION:  # the parked history to the checkpoint, then this machine's: each step once
        assert sorted(m.step for m in c.get_metric_history(run_id, key)) == list(range(30)), key

    shipped = _hilma_popen("ship", h, "--name", "parked_test", "--spec", spec, "--artifacts", art,
                           "--to", tmp_path / "pretrained")
    out = shipped.communicate(timeout=120)[0]
    assert shipped.returncode == 0, out
    assert f"removed its parked copy {parked_root / h} (the job is complete)" in out
    assert not (parked_root / h).exists()
