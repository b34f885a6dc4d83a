"""The StepOStone graph end to end with smoke budgets: a real controller PPO, the depth + GRU planner and its
state-only ablation (PPO), Table II on the training sim and the gazebo-like suite (a table, plots, one MLflow child
run per (policy, suite)), and `hilma eval` of the depth planner on the stepostone suite."""

from __future__ import annotations

import json
import time
from pathlib import Path

from conftest import SPECS, hilma
from hilma.tracking import default_tracking_uri

SUITES = ("stepostone", "stepostone-16", "stepostone-gazebo-like")
PLANNERS = ("stepostone_planner", "stepostone_state_only")
ROWS = (*PLANNERS, "nominal_gait")  # the spec's nominal_gait_row: the controller's nominal gait after the planners


def test_stepostone_smoke_run(tmp_path):
    """About a minute on the 2-core machine beside another training: not marked slow."""
    from mlflow.tracking import MlflowClient

    t0 = time.time()
    art = tmp_path / "art"
    out = hilma("run", SPECS / "stepostone.yaml", "--smoke", "--artifacts", art, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| stepostone_state_only | stepostone-gazebo-like | gazebo-like | **average** |" in out.stdout
    graph = json.loads((art / "experiments" / "stepostone" / "graph.json").read_text())
    jobs = {j["name"]: j["hash"] for j in graph["jobs"]}
    for name, depth in zip(PLANNERS, (True, False)):
        planner = art / "jobs" / jobs[name]
        res = json.loads((planner / "result.json").read_text())
        assert res["iterations"] == 2 and res["depth"] is depth and res["domain"] == "train"
        assert (planner / "policy" / "policy.onnx").exists() and (planner / "policy" / "actor.pt").exists()
        contract = json.loads((planner / "policy" / "policy_contract.json").read_text())
        assert contract["recurrent"] is depth and ("depth" in contract["inputs"]) is depth
    evaluate = art / "jobs" / jobs["evaluate"]
    table = (evaluate / "table.md").read_text()
    assert "| stones passed | stepped on or hit | % hit | % avoided | robot fell |" in table
    results = json.loads((evaluate / "results.json").read_text())["results"]
    assert [(r["policy"], r["suite"], r["domain"]) for r in results] == [
        (p, s, "gazebo-like" if s.endswith("gazebo-like") else "train") for p in ROWS for s in SUITES]
    assert all(not r["depth"] for r in results if r["policy"] == "nominal_gait")
    for r in results:
        assert (evaluate / "plots" / f"{r['policy']}_{r['suite']}.png").stat().st_size > 10_000
        assert r["attempts"] == len(r["trials"]) == 1 and {"stones_passed", "stones_hit"} <= set(r["trials"][0])
        # a video of trial 1 with the depth inset (the state-only planner's without), or the line saying why not
        assert (Path(r["video"]).stat().st_size > 1000) if "video" in r else "rendering" in r["video_error"]

    client = MlflowClient(default_tracking_uri(art))
    runs = client.search_runs([client.get_experiment_by_name("stepostone").experiment_id])
    ev_job = [r for r in runs if r.data.tags.get("hilma.job_kind") == "evaluate"][0]
    evals = [r for r in runs if r.data.tags["hilma.kind"] == "evaluation"
             and r.data.tags["mlflow.parentRunId"] == ev_job.info.run_id]
    assert sorted((r.data.params["method"], r.data.params["suite"]) for r in evals) == sorted(
        (p, s) for p in ROWS for s in SUITES)
    nominal = [r for r in evals if r.data.params["method"] == "nominal_gait"][0]
    assert nominal.data.params["policy_kind"] == "train_controller"
    assert {"stones_passed_mean", "stones_hit_mean", "fall_rate_ci_low", "met_not_hit_rate"} <= set(evals[0].data.metrics)

    planner = art / "jobs" / jobs["stepostone_planner"]
    ev = hilma("eval", "--suite", "stepostone", "--policy", str(planner), "--artifacts", art, "--smoke", "--json",
               "--plots", tmp_path / "plots")
    assert ev.returncode == 0, ev.stderr[-2000:]
    r = json.loads(ev.stdout)["results"][0]
    assert r["suite"] == "stepostone" and r["domain"] == "train" and r["attempts"] == 1 and r["depth"]
    assert len(list((tmp_path / "plots").glob("*_stepostone.png"))) == 1
    print(f"stepostone smoke run: {time.time() - t0:.0f} s")
