"""Benchmarks run end to end with tiny settings and report every figure (speeds are not asserted)."""

from __future__ import annotations

import json
import math

import pytest

from conftest import hilma
from hilma.eval.bench import bench_env, bench_learner

ENV_NUMBERS = ("raw_physics_steps_per_s", "env_physics_steps_per_s", "policy_steps_per_s", "env_over_raw", "pairs",
               "num_envs", "threads", "substeps")
ENV_KEYS = {*ENV_NUMBERS, "actions", "machine", "date", "mujoco", "peak_rss_mb"}
LEARNER_NUMBERS = ("collection_samples_per_s", "update_samples_per_s", "total_samples_per_s",
                   "collection_fraction", "num_envs", "num_steps_per_env", "iterations")


def _positive_finite(out: dict, keys) -> None:
    for k in keys:
        assert isinstance(out[k], (int, float)) and math.isfinite(out[k]) and out[k] > 0, (k, out[k])


def _machine(out: dict) -> None:
    assert out["machine"]["cpu"] and out["machine"]["cores"] >= 1
    assert out["date"][:2] == "20"


@pytest.mark.parametrize("actions", ["policy", "noise"])
def test_bench_env_reports_every_figure(actions):
    out = bench_env(num_envs=8, threads=2, seconds=0.3, actions=actions)
    assert set(out) == ENV_KEYS and out["actions"] == actions
    _positive_finite(out, ENV_NUMBERS)
    assert (out["num_envs"], out["threads"], out["substeps"]) == (8, 2, 4)
    assert math.isclose(out["env_physics_steps_per_s"], out["policy_steps_per_s"] * out["substeps"], rel_tol=1e-3)
    _machine(out)


def test_bench_learner_reports_every_figure():
    out = bench_learner(num_envs=8, iterations=1, torch_threads=1)  # 1 thread: quick even on a busy machine
    _positive_finite(out, LEARNER_NUMBERS)
    assert out["iterations"] == 1 and out["num_envs"] == 8
    assert out["collection_fraction"] < 1
    assert out["total_samples_per_s"] < min(out["collection_samples_per_s"], out["update_samples_per_s"])
    _machine(out)


def test_bench_env_cli_prints_json():
    res = hilma("bench", "env", "--json", "--num-envs", "8", "--seconds", "0.5", timeout=120)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert set(out) == ENV_KEYS
    _positive_finite(out, ENV_NUMBERS)
    assert out["num_envs"] == 8 and out["actions"] == "policy"
    bad = hilma("bench", "env", "--actions", "random", timeout=60)
    assert bad.returncode == 2 and "--actions" in bad.stderr and "Traceback" not in bad.stderr


def test_bench_planner_reports_positive_rates():
    from hilma.eval.bench import bench_planner

    out = bench_planner(seconds=0.8, num_envs=2)
    for key in ("droq_updates_per_s", "droq_critic_steps_per_s", "planner_env_steps_per_s",
                "serial_planner_steps_per_s", "pipelined_planner_steps_per_s", "pipelined_over_serial"):
        assert out[key] > 0 and math.isfinite(out[key]), key
    assert out["droq_critic_steps_per_s"] == pytest.approx(out["droq_updates_per_s"] * out["utd_ratio"])


@pytest.mark.parametrize("method", ["amp", "motion_tracking"])
def test_bench_baseline_times_each_update_thread_count(method):
    from hilma.eval.bench import bench_baseline

    out = bench_baseline(method, num_envs=4, iterations=1, update_threads=(1, 2))
    assert out["method"] == method
    assert [r["update_threads"] for r in out["rows"]] == [1, 2]
    for row in out["rows"]:
        assert row["collection_s_per_it"] > 0 and row["update_s_per_it"] > 0
        assert row["s_per_it"] == pytest.approx(row["collection_s_per_it"] + row["update_s_per_it"], abs=2e-3)
        assert row["budget_hours"] == pytest.approx(row["s_per_it"] * out["budget_iterations"] / 3600, rel=0.05)
    bad = hilma("bench", "baseline", "--update-threads", "1,x", timeout=60)
    assert bad.returncode == 2 and "--update-threads" in bad.stderr and "Traceback" not in bad.stderr
    bad = hilma("bench", "baseline", "--method", "amps", timeout=60)
    assert bad.returncode == 2 and "--method: must be one of" in bad.stderr


def test_bench_eval_times_both_ways_and_finds_the_same_attempts():
    """`hilma bench eval --smoke`: the one-thread, run-to-the-end evaluation and the suite's threads with ended
    attempts held give the same attempts (every path); a non-NavLoad suite is one line, exit 2."""
    res = hilma("bench", "eval", "--suite", "real-like", "--smoke", "--json", timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    assert out["attempts"] == 2 and out["same_attempts"] is True and out["threads"] == 2
    _positive_finite(out, ("one_thread_run_to_the_end_s", "suite_threads_ended_held_s", "speedup"))
    bad = hilma("bench", "eval", "--suite", "dribble-uturn", timeout=120)
    assert bad.returncode == 2 and "NavLoad" in bad.stderr and "Traceback" not in bad.stderr


def test_bench_depth_update_finds_the_same_latents_both_ways():
    """`hilma bench depth-update`: the StepOStone model's update path and the every-padded-frame reference give the
    same latents on a minibatch with padding."""
    res = hilma("bench", "depth-update", "--num-envs", "8", "--steps", "12", "--episode-steps", "4", "--repeats", "1",
                "--json", timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    assert out["same_latents"] is True and out["padded_frames"] > out["valid_frames"] == 2 * 12
    _positive_finite(out, ("every_padded_frame_nchw_s", "valid_frames_channels_last_s", "speedup"))
    _machine(out)


def test_bench_calls_leave_torch_threads_as_they_found_them():
    """In-process benches set torch's thread count for their own work only (`using_torch_threads`): a caller's
    count survives them."""
    import torch

    from hilma.eval.bench import bench_depth_update

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        out = bench_depth_update(num_envs=8, steps=6, episode_steps=3, repeats=1, threads=1)
        assert out["torch_threads"] == 1 and torch.get_num_threads() == 2
        bench_learner(num_envs=4, iterations=1, threads=1, torch_threads=1)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
