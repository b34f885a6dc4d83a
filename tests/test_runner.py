"""The runner end to end: real Ray, real MLflow (sqlite), real MuJoCo jobs; cache, kill and resume, cluster."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest


from conftest import SPECS, hilma
from hilma.compile import compile_experiment
from hilma.tracking import default_tracking_uri
from hilma.spec.catalog import load_experiment

LONG_STAND = "name: long_stand\nseed: 0\nstages:\n  - {name: stand, kind: stand, duration_s: 30.0, num_envs: 64}\n"


def _job_hash(spec: Path, name: str, smoke: bool = False) -> str:
    exp, suites = load_experiment(spec)
    return compile_experiment(exp, suites, smoke=smoke).job(name).hash


def _wait_for(predicate, timeout: float, what: str):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def test_smoke_run_is_tracked_and_then_cached(tmp_path):
    from mlflow.tracking import MlflowClient

    art = tmp_path / "art"
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", art)
    assert out.returncode == 0, out.stderr[-3000:]
    h = _job_hash(SPECS / "stand.yaml", "stand", smoke=True)
    assert (art / "jobs" / h / "result.json").exists()

    client = MlflowClient(default_tracking_uri(art))
    exp = client.get_experiment_by_name("stand")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags.get("hilma.job_kind") == "experiment"]
    children = [r for r in runs if r.data.tags.get("hilma.job_kind") == "stand"]
    assert len(parents) == 1 and len(children) == 1
    child = children[0]
    assert child.data.tags["mlflow.parentRunId"] == parents[0].info.run_id
    assert child.data.tags["hilma.spec_hash"] == h and child.data.tags["hilma.smoke"] == "True"
    assert child.data.params["stage.num_envs"] == "2" and child.info.status == "FINISHED"
    heights = client.get_metric_history(child.info.run_id, "stand/trunk_height_m")
    assert heights and all(0.15 < m.value < 0.4 for m in heights)
    names = {a.path for a in client.list_artifacts(child.info.run_id)}
    assert {"spec.json", "result.json", "checkpoints"} <= names

    again = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", art)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"[cache] stand: hash {h} already completed" in again.stdout
    runs = client.search_runs([exp.experiment_id])
    assert len([r for r in runs if r.data.tags.get("hilma.job_kind") == "stand"]) == 1  # not rerun
    listing = hilma("ls", "--artifacts", art)
    assert f"stand            stand             {h}  completed" in listing.stdout

    # --rerun trains afresh (not resumed from the last checkpoint) and keeps the previous result aside
    first = json.loads((art / "jobs" / h / "result.json").read_text())
    rerun = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", art, "--rerun", "stand")
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    kept = [p for p in (art / "jobs").iterdir() if p.name.startswith(f"{h}.replaced-")]
    assert len(kept) == 1 and f"[rerun] stand: its previous result is kept in {kept[0]}" in rerun.stdout
    assert json.loads((kept[0] / "result.json").read_text()) == first
    second = json.loads((art / "jobs" / h / "result.json").read_text())
    assert second["mlflow_run_id"] != first["mlflow_run_id"]
    assert (art / "jobs" / h / "attempts.log").read_text().count("pid=") == 1  # a fresh folder


def _start_long_stand(tmp_path, write, *args, **popen_kw):
    """A `hilma run` of a long stand job in the background, returned once its first checkpoint exists."""
    spec = write("long_stand.yaml", LONG_STAND)
    art = tmp_path / "art"
    job_dir = art / "jobs" / _job_hash(spec, "stand")
    proc = subprocess.Popen([sys.executable, "-m", "hilma", "run", str(spec), "--artifacts", str(art), *args],
                            **popen_kw)
    try:
        _wait_for(lambda: (job_dir / "checkpoints" / "stand.pt").exists(), 120, "first checkpoint")
    except BaseException:
        proc.kill()
        raise
    return spec, art, job_dir, proc


@pytest.mark.slow  # run by .ci/run after the default tests
def test_killed_worker_is_retried_and_resumes(tmp_path, write):
    spec, art, job_dir, proc = _start_long_stand(tmp_path, write, stdout=subprocess.PIPE,
                                                 stderr=subprocess.STDOUT, text=True)
    try:
        pid = int((job_dir / "attempts.log").read_text().split("pid=")[1].split()[0])
        os.kill(pid, signal.SIGKILL)  # the worker dies mid-job; Ray retries it
        output, _ = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 0, output[-3000:]
    assert len((job_dir / "attempts.log").read_text().splitlines()) == 2
    assert "resuming from checkpoint at t =" in output
    assert (job_dir / "result.json").exists()


@pytest.mark.slow  # run by .ci/run after the default tests
def test_job_killed_past_its_retries_is_one_line_and_keeps_its_checkpoint(tmp_path, write):
    runner = write("no_retries.yaml", "name: no_retries\nmax_retries: 0\n")
    spec, art, job_dir, proc = _start_long_stand(tmp_path, write, "--runner", str(runner),
                                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pid = int((job_dir / "attempts.log").read_text().split("pid=")[1].split()[0])
        os.kill(pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 2 and "Traceback" not in err, err[-3000:]
    line = err.strip().splitlines()[-1]
    assert line.startswith("[failed] stand: ") and "checkpoints are kept" in line
    assert (job_dir / "checkpoints" / "stand.pt").exists() and not (job_dir / "result.json").exists()


@pytest.mark.slow  # run by .ci/run after the default tests
def test_killed_run_resumes_from_checkpoint(tmp_path, write):
    spec, art, job_dir, proc = _start_long_stand(tmp_path, write, stdout=subprocess.DEVNULL,
                                                 stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        time.sleep(1.0)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the whole run (driver, Ray, workers) is killed
        proc.wait()
    assert not (job_dir / "result.json").exists()
    out = hilma("run", spec, "--artifacts", art)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "resuming from checkpoint at t =" in out.stdout
    assert (job_dir / "result.json").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, timeout_s: float) -> bool:
    end = time.time() + timeout_s
    while time.time() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.5)
    return False


@pytest.mark.slow  # run by .ci/run after the default tests
def test_cluster_runner_against_loopback_head(tmp_path, write):
    ray_bin = Path(sys.executable).with_name("ray")
    port = _free_port()
    # --block keeps the head's processes in this process group, so the test stops only them (`ray stop`
    # would kill every Ray on the machine, a researcher's running `hilma run` included). Started as
    # runners/cluster.yaml says: listening on loopback only, which hilma has to dial as 127.0.0.1.
    head = subprocess.Popen([str(ray_bin), "start", "--head", "--block", "--node-ip-address=127.0.0.1",
                             f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                             "--disable-usage-stats"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, env={**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"})
    try:
        assert _wait_for_port(port, 120), "the Ray head did not start"
        runner = write("cluster.yaml", f"name: loopback\naddress: 127.0.0.1:{port}\n")
        out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art", "--runner", runner)
        assert out.returncode == 0, out.stderr[-3000:]
        assert "[done] stand" in out.stdout
        assert "Started a local Ray instance" not in out.stdout + out.stderr  # it used the cluster
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait(timeout=60)
    # The killed head leaves its cluster record behind; a local run starts its own Ray all the same.
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art2")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Started a local Ray instance" in out.stdout + out.stderr


def test_unreachable_cluster_is_a_user_error(tmp_path, write):
    runner = write("cluster.yaml", f"name: nowhere\naddress: 127.0.0.1:{_free_port()}\n")
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "art", "--runner", runner,
                timeout=300)
    assert out.returncode == 2 and "cannot connect to Ray" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.slow  # run by .ci/run after the default tests; test_mlflow_scheme runs cached shipped jobs by default
def test_shipped_job_is_the_cached_result_of_its_hash(tmp_path):
    art, zoo = tmp_path / "art", tmp_path / "zoo"
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", art)
    assert out.returncode == 0, out.stderr[-2000:]
    h = _job_hash(SPECS / "stand.yaml", "stand", smoke=True)
    shipped = hilma("ship", h, "--name", "stand_smoke", "--spec", "specs/stand.yaml", "--artifacts", art,
                    "--to", zoo)
    assert shipped.returncode == 0, shipped.stderr
    report = (zoo / "stand_smoke" / "REPORT.md").read_text()
    assert f"spec hash `{h}`" in report and "hilma run specs/stand.yaml" in report and "seed: 0" in report
    # the curve ships with it (metrics.json, read from the job's MLflow run) ...
    from mlflow.tracking import MlflowClient

    curve = json.loads((zoo / "stand_smoke" / "metrics.json").read_text())
    heights = MlflowClient(default_tracking_uri(art)).get_metric_history(
        json.loads((art / "jobs" / h / "result.json").read_text())["mlflow_run_id"], "stand/trunk_height_m")
    assert curve["stand/trunk_height_m"] == [[m.step, m.value] for m in sorted(heights, key=lambda m: m.step)]
    assert "## Training curve" in report and "`metrics.json`" in report
    fresh = hilma("run", SPECS / "stand.yaml", "--smoke", "--artifacts", tmp_path / "fresh",
                  env={"HILMA_PRETRAINED_ROOT": str(zoo)})
    assert fresh.returncode == 0, fresh.stderr[-2000:]
    assert f"[cache] stand: hash {h} already completed (pretrained:stand_smoke)" in fresh.stdout
    # ... and a run that finds the job cached logs it as a run with that curve, tagged hilma.cached
    c = MlflowClient(default_tracking_uri(tmp_path / "fresh"))
    (cached,) = c.search_runs([c.get_experiment_by_name("stand").experiment_id], "tags.`hilma.cached` = 'true'")
    assert cached.data.tags["hilma.pretrained"] == "stand_smoke" and cached.data.tags["hilma.spec_hash"] == h
    assert cached.data.tags["hilma.curve"].startswith("metrics.json: ")
    assert [[m.step, m.value] for m in sorted(c.get_metric_history(cached.info.run_id, "stand/trunk_height_m"),
                                              key=lambda m: m.step)] == curve["stand/trunk_height_m"]
    missing = hilma("ship", "0123456789ab", "--name", "x", "--spec", "s.yaml", "--artifacts", art, "--to", zoo)
    assert missing.returncode == 2 and "not a completed job" in missing.stderr


def test_ui_serves_the_store_on_loopback(tmp_path):
    import urllib.request

    art = tmp_path / "art"
    art.mkdir()
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "hilma", "ui", "--artifacts", str(art), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        def up():
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2) as r:
                    return r.status == 200
            except OSError:
                return False

        _wait_for(up, 120, "the MLflow UI")
        if shutil.which("ss"):
            listening = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout
            assert f"127.0.0.1:{port}" in listening and f"0.0.0.0:{port}" not in listening
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


@pytest.mark.slow  # run by .ci/run after the default tests
def test_extending_the_budget_continues_training(tmp_path):
    art = tmp_path / "art"
    tiny = ["--set", "stages.controller.budget.num_envs=4", "--set", "stages.controller.algorithm.num_steps_per_env=8",
            "--set", "stages.controller.eval_suite=null", "--set", "stages.controller.budget.checkpoint_every=1"]
    spec = SPECS / "controller" / "go1_trot.yaml"
    first = hilma("run", spec, *tiny, "--set", "stages.controller.budget.iterations=2", "--artifacts", art)
    assert first.returncode == 0, first.stderr[-2000:]
    longer = hilma("run", spec, *tiny, "--set", "stages.controller.budget.iterations=3", "--artifacts", art)
    assert longer.returncode == 0, longer.stderr[-2000:]
    assert "(same spec but its budget) from iteration 2" in longer.stdout
    results = [json.loads(p.read_text()) for p in art.glob("jobs/*/result.json")]
    assert sorted(r["iterations"] for r in results) == [2, 3]
    assert [r["continued_from"] for r in results if r["iterations"] == 3][0] is not None


def test_ship_leaves_big_files_behind_and_says_so(tmp_path, monkeypatch):
    from hilma.run import ship as ship_mod
    from hilma.storage import atomic_write_json

    job = tmp_path / "art" / "jobs" / "abc"
    (job / "policy").mkdir(parents=True)
    (job / "checkpoints").mkdir()
    atomic_write_json(job / "result.json", {"status": "completed", "job": "p", "kind": "train_planner",
                                            "hash": "abc", "samples": 10})
    from hilma.compile import compile_experiment
    from hilma.spec.catalog import load_experiment

    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", ["seed=3"])
    atomic_write_json(job / "spec.json", compile_experiment(exp, suites).job("base_planner").spec.dump())
    (job / "policy" / "planner.pt").write_bytes(b"x" * 1000)
    (job / "checkpoints" / "planner.pt").write_bytes(b"x" * 300_000)
    monkeypatch.setattr(ship_mod, "MAX_FILE_MB", 0.1)
    dst = ship_mod.ship(str(job), "p", tmp_path / "art", "specs/x.yaml", to=tmp_path / "zoo")
    assert (dst / "policy" / "planner.pt").exists() and not (dst / "checkpoints" / "planner.pt").exists()
    assert "`checkpoints/planner.pt` (0 MB)" in (dst / "REPORT.md").read_text()
