"""The Dribble graph end to end with smoke budgets: a real controller PPO, the PPO Dribble planner and its five
fine-tuned stages (each from the one before, the last with PPO's left-right symmetry), the last one's evaluation on the four Dribble suites (tables, Fig.
5-style plots, one MLflow child run per (policy, suite)), and `hilma eval` of the planner on dribble-uturn with plots
and a video."""

from __future__ import annotations

import json
import time
from pathlib import Path

from conftest import SPECS, hilma
from hilma.tracking import default_tracking_uri

SUITES = ("dribble-tracking", "dribble-uturn", "dribble-tracking-gazebo-like", "dribble-uturn-gazebo-like")


def test_dribble_smoke_run(tmp_path):
    """About a minute on the 2-core machine beside another training: not marked slow."""
    from mlflow.tracking import MlflowClient

    t0 = time.time()
    art = tmp_path / "art"
    out = hilma("run", SPECS / "dribble.yaml", "--smoke", "--artifacts", art, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| dribble_symmetric | dribble-uturn-gazebo-like | gazebo-like |" in out.stdout
    for stage, source in (("dribble_direction", "dribble_planner"), ("dribble_angle", "dribble_direction"),
                          ("dribble_walk", "dribble_angle"), ("dribble_lateral", "dribble_walk"),
                          ("dribble_symmetric", "dribble_lateral")):
        assert f"[{stage}] actor and critic initialised from {source}'s actor.pt, critic.pt" in out.stdout + out.stderr
    assert "[dribble_symmetric] left-right symmetry in the update: data augmentation True, mirror loss weight 1.0" \
        in out.stdout + out.stderr
    graph = json.loads((art / "experiments" / "dribble" / "graph.json").read_text())
    jobs = {j["name"]: j["hash"] for j in graph["jobs"]}
    planner = art / "jobs" / jobs["dribble_symmetric"]
    res = json.loads((planner / "result.json").read_text())
    assert res["iterations"] == 2 and res["samples"] == 2 * 8 * 4 and res["domain"] == "train"
    assert (planner / "policy" / "policy.onnx").exists() and (planner / "policy" / "actor.pt").exists()
    assert sorted(p.name for p in (planner / "checkpoints").glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    evaluate = art / "jobs" / jobs["evaluate"]
    table = (evaluate / "table.md").read_text()
    assert "| ball velocity RMSE (m/s) |" in table and "| passed |" in table
    for suite in SUITES:
        assert (evaluate / "plots" / f"dribble_symmetric_{suite}.png").stat().st_size > 10_000
    results = json.loads((evaluate / "results.json").read_text())["results"]
    assert [(r["suite"], r["domain"]) for r in results] == [
        ("dribble-tracking", "train"), ("dribble-uturn", "train"), ("dribble-tracking-gazebo-like", "gazebo-like"),
        ("dribble-uturn-gazebo-like", "gazebo-like")]
    assert (evaluate / "table.csv").read_text().startswith("method,suite,domain,")
    for r in results:  # a video of each U-turn's first episode, or the one line saying why there is none
        if "uturn" in r["suite"]:
            assert (Path(r["video"]).stat().st_size > 1000) if "video" in r else "rendering" in r["video_error"]

    client = MlflowClient(default_tracking_uri(art))
    exp = client.get_experiment_by_name("dribble")
    runs = client.search_runs([exp.experiment_id])
    kinds = sorted(r.data.tags["hilma.job_kind"] for r in runs if r.data.tags["hilma.kind"] != "evaluation")
    assert kinds == ["evaluate", "experiment", "train_controller"] + ["train_planner"] * 6
    ev_job = [r for r in runs if r.data.tags.get("hilma.job_kind") == "evaluate"][0]
    evals = [r for r in runs if r.data.tags["hilma.kind"] == "evaluation"
             and r.data.tags["mlflow.parentRunId"] == ev_job.info.run_id]
    assert sorted((r.data.params["method"], r.data.params["suite"], r.data.params["domain"]) for r in evals) == sorted(
        ("dribble_symmetric", s, "gazebo-like" if s.endswith("gazebo-like") else "train") for s in SUITES)
    uturns = [r for r in evals if "uturn" in r.data.params["suite"]]
    assert len({frozenset(r.data.metrics) for r in uturns}) == 1 and "uturn_pass_rate_ci_low" in uturns[0].data.metrics
    tracking = [r for r in evals if "tracking" in r.data.params["suite"]]
    assert "ball_vel_rmse_m_s" in tracking[0].data.metrics and "fall_rate" in tracking[0].data.metrics

    plots, video = tmp_path / "plots", tmp_path / "uturn.mp4"
    args = ["eval", "--suite", "dribble-uturn", "--policy", str(planner), "--artifacts", art, "--smoke", "--json",
            "--plots", plots]
    ev = hilma(*args, "--video", video, env={"MUJOCO_GL": "egl"})
    rendered = not (ev.returncode == 2 and "offscreen rendering unavailable" in ev.stderr)
    if not rendered:  # no offscreen GL on this machine: a one-line user error; the rest must still work
        ev = hilma(*args)
    assert ev.returncode == 0, ev.stderr[-2000:]
    data = json.loads(ev.stdout)
    r = data["results"][0]
    assert r["suite"] == "dribble-uturn" and r["domain"] == "train" and r["attempts"] == 1
    assert [p.stat().st_size > 10_000 for p in plots.glob("*_dribble-uturn.png")] == [True]
    if rendered:
        assert Path(r["video"]).stat().st_size > 1000
    kid = client.get_run(r["mlflow_run_id"])  # hilma eval's child run: the evaluate job's metric names
    assert kid.data.params["suite"] == "dribble-uturn" and set(kid.data.metrics) == set(uturns[0].data.metrics)
    print(f"dribble smoke run: {time.time() - t0:.0f} s")
