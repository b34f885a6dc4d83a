"""Controller tracking evaluation on a real (untrained, as-training-builds-it) actor: REFs, metrics, CLI, ONNX."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from conftest import SPECS, hilma
from hilma.compile import compile_experiment
from hilma.errors import HilmaUserError
from hilma.eval.cli_eval import evaluate_cli
from hilma.eval.policy_ref import load_policy, resolve_policy_ref
from hilma.eval.controller import evaluate_controller
from hilma.run.jobs.controller import evaluate_controller_job, make_env, policy_contract
from hilma.learn.export import export_actor, onnx_actions
from hilma.learn.ppo import HilmaOnPolicyRunner, train_config
from hilma import store
from hilma.run.context import JobContext
from hilma.storage import atomic_write_json
from hilma.spec.catalog import load_experiment

METRICS = ("ee_rms_m", "ee_rms_stance_m", "vx_rmse", "vy_rmse", "yaw_rate_rmse", "falls", "episodes", "steps",
           "transient_excluded_s", "rows", "summary", "policy", "suite")


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """A controller job dir as training leaves it: spec.json, checkpoints/model_0.pt, policy/{actor.pt,onnx,...}."""
    exp, suites = load_experiment(SPECS / "controller" / "go1_trot.yaml")
    spec_job = compile_experiment(exp, suites, smoke=True).job("controller")
    root = tmp_path_factory.mktemp("artifacts")
    job_dir = root / "jobs" / spec_job.hash
    atomic_write_json(job_dir / "spec.json", spec_job.spec.dump())
    ctx = JobContext(job=spec_job, dir=job_dir, inputs={}, run=None)
    torch.manual_seed(0)
    env = make_env(ctx, num_envs=4)
    cfg = train_config(ctx.stage.algorithm, 1, ctx.stage.observation.privileged_critic, seed=ctx.seed)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = HilmaOnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    actor = runner.alg.get_policy()
    actor.train()
    observations = []
    for _ in range(3):  # as in rollouts: the normalizer sees real observations (non-trivial mean/std)
        obs, *_ = env.step(torch.zeros(4, env.num_actions))
        actor.update_normalization(obs)
        observations.append(obs["policy"].clone())
    runner.save(str(ctx.checkpoint_dir / "model_0.pt"))
    export_actor(actor, job_dir / "policy", policy_contract(env, ctx.stage))
    torch.save({"actor_state_dict": actor.state_dict()}, job_dir / "policy" / "actor.pt")
    atomic_write_json(job_dir / "result.json", {"status": "completed", "hash": spec_job.hash})
    env.sim.close()
    return {"root": root, "dir": job_dir, "job": spec_job, "suites": suites, "obs": torch.cat(observations),
            "actor": actor.eval()}


def test_refs_resolve(job, tmp_path, monkeypatch):
    d = job["dir"]
    assert resolve_policy_ref(str(d)).job_dir == d.resolve()
    assert resolve_policy_ref(str(d / "policy")).job_dir == d.resolve()
    assert resolve_policy_ref(d.name, job["root"]).job_dir == d.resolve()  # a bare job hash
    ck = resolve_policy_ref(str(d / "checkpoints" / "model_0.pt"))
    assert ck.job_dir == d.resolve() and ck.weights.name == "model_0.pt" and ck.spec.kind == "train_controller"
    monkeypatch.setattr(store, "PRETRAINED_ROOT", tmp_path / "pretrained")
    shutil.copytree(d, tmp_path / "pretrained" / "tiny")
    pre = resolve_policy_ref("pretrained:tiny")
    assert pre.job_dir == (tmp_path / "pretrained" / "tiny").resolve()
    # the checkpoint and the exported actor hold the same weights
    obs = job["obs"][:2]
    assert torch.allclose(load_policy(ck)[0](obs), load_policy(pre)[0](obs))


def test_bad_refs(job, tmp_path, monkeypatch):
    monkeypatch.setattr(store, "PRETRAINED_ROOT", tmp_path / "pretrained")
    (tmp_path / "empty").mkdir()
    stray = tmp_path / "stray.pt"
    stray.write_bytes(b"not a checkpoint")
    stand = tmp_path / "stand"
    stand.mkdir()
    atomic_write_json(stand / "spec.json", {**job["job"].spec.dump(), "kind": "stand",
                                            "stage": {"kind": "stand", "name": "stand"}})
    broken = tmp_path / "broken" / "checkpoints"
    broken.mkdir(parents=True)
    shutil.copy(job["dir"] / "spec.json", broken.parent / "spec.json")
    (broken / "ppo.pt").write_bytes(b"truncated")
    for ref in ("pretrained:nope", str(tmp_path / "missing"), str(tmp_path / "empty"), str(stray), str(stand),
                str(broken.parent), str(broken / "ppo.pt")):
        with pytest.raises(HilmaUserError) as err:
            load_policy(ref)
        assert len(err.value.lines) == 1 and err.value.lines[0].startswith(f"{ref}: "), err.value.lines


def test_evaluate_smoke_suite(job):
    policy, res = load_policy(str(job["dir"]))
    out = evaluate_controller(policy, res.spec, job["suites"]["controller-tracking"], smoke=True)
    assert set(METRICS) <= set(out)
    assert math.isfinite(out["ee_rms_m"]) and out["ee_rms_m"] > 0
    assert isinstance(out["falls"], int) and 0 <= out["falls"] <= out["episodes"] == 1
    assert out["transient_excluded_s"] == 0.5 and out["steps"] > 0 and len(out["rows"]) == 1
    assert out["rows"][0]["fell"] == (out["falls"] == 1)
    # fixed seeds, deterministic actions: the same numbers again
    again = evaluate_controller(policy, res.spec, job["suites"]["controller-tracking"], smoke=True)
    assert again["ee_rms_m"] == out["ee_rms_m"] and again["steps"] == out["steps"]


def test_evaluate_controller_job_writes_report(job, tmp_path):
    shutil.copytree(job["dir"] / "policy", tmp_path / "policy")
    ctx = JobContext(job=job["job"], dir=tmp_path, inputs={}, run=None)
    out = evaluate_controller_job(ctx, ctx.spec.suite("controller-tracking"))
    assert out["report"] == "eval/report.json"
    report = json.loads((tmp_path / "eval" / "report.json").read_text())
    assert report["ee_rms_m"] == out["ee_rms_m"] and report["episodes"] == 1
    assert "swing-foot RMS" in (tmp_path / "eval" / "report.md").read_text()
    assert out["plots"] == ["eval/foot_tracking.png"] and (tmp_path / out["plots"][0]).stat().st_size > 10_000


def test_cli_eval_json(job, tmp_path):
    args = ["eval", "--suite", "controller-tracking", "--policy", job["dir"], "--smoke", "--json",
            "--artifacts", job["root"]]
    out = hilma(*args, "--video", tmp_path / "ep.mp4", "--plots", tmp_path / "plots")
    rendered = not (out.returncode == 2 and "offscreen rendering unavailable" in out.stderr)
    if not rendered:  # no offscreen GL on this machine: a one-line user error, exit 2; the rest must still work
        # one line says so; the others on stderr are the evaluation's progress lines before it
        assert len([x for x in out.stderr.strip().splitlines() if not x.startswith("[eval] ")]) == 1
        out = hilma(*args, "--plots", tmp_path / "plots")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    r = data["results"][0]
    assert math.isfinite(r["ee_rms_m"]) and r["ee_rms_m"] > 0 and r["episodes"] == 1
    assert "| swing foot RMS (cm) |" in data["table"]
    assert (tmp_path / "plots" / "foot_tracking.png").exists()
    if rendered:  # MP4 where an ffmpeg binary exists, else the GIF fallback
        assert r["video"].endswith((".mp4", ".gif")) and Path(r["video"]).stat().st_size > 1000
    # the evaluation is an MLflow run of its own (real store, read back): metrics, video, plots, JSON
    from hilma.tracking import client, default_tracking_uri

    c = client(default_tracking_uri(job["root"]))
    run = c.get_run(data["mlflow_run_id"])
    assert run.info.status == "FINISHED" and run.data.tags["hilma.suite"] == "controller-tracking"
    logged = {f.path for f in c.list_artifacts(run.info.run_id)}
    assert {"plots", "eval.json"} <= logged
    # the numbers are on its one child run (policy x suite), hilma.tracking.log_evaluation's scheme
    child = c.get_run(r["mlflow_run_id"])
    assert child.data.tags["mlflow.parentRunId"] == run.info.run_id and child.data.tags["hilma.kind"] == "evaluation"
    assert child.data.metrics["ee_rms_m"] == pytest.approx(r["ee_rms_m"]) and "falls" in child.data.metrics
    assert child.data.params["suite"] == "controller-tracking"
    assert child.data.params["policy_kind"] == "train_controller"
    assert child.data.params["policy_hash"] == job["job"].hash and child.data.params["attempts"] == "1"
    assert [f.path for f in c.list_artifacts(child.info.run_id, "plots")] == ["plots/foot_tracking.png"]
    if rendered:
        assert [f.path for f in c.list_artifacts(child.info.run_id, "video")] == [f"video/{Path(r['video']).name}"]


def test_cli_eval_errors(job):
    with pytest.raises(HilmaUserError, match="pass --policy"):
        evaluate_cli("controller-tracking", [], job["root"], smoke=True)
    with pytest.raises(HilmaUserError, match="not a trained planner"):  # a controller on a NavLoad suite
        evaluate_cli("gazebo-like", [str(job["dir"])], job["root"])
    out = hilma("eval", "--suite", "controller-tracking", "--policy", "pretrained:nope", "--smoke")
    assert out.returncode == 2 and "pretrained:nope" in out.stderr and "Traceback" not in out.stderr


def test_onnx_matches_torch_actor(job):
    policy, _ = load_policy(str(job["dir"]))
    obs = job["obs"]
    torch_actions = policy(obs).numpy()
    # the exported graph has a fixed batch of 1 (no dynamic axes): one observation at a time
    onnx = np.concatenate([onnx_actions(job["dir"] / "policy" / "policy.onnx", o[None]) for o in obs.numpy()])
    assert onnx.shape == torch_actions.shape == (len(obs), 12)
    np.testing.assert_allclose(onnx, torch_actions, rtol=1e-4, atol=1e-5)
    # the rebuilt actor is the one training built (weights and normalizer), not a fresh initialization
    with torch.inference_mode():
        trained = job["actor"](TensorDict({"policy": obs}, batch_size=[len(obs)])).numpy()
    np.testing.assert_array_equal(trained, torch_actions)
