"""`hilma eval --policy JOB/checkpoints/model_N.pt`: a PPO planner's or baseline's checkpoint evaluates as the job's
policy at that iteration (a job still training, parked, or a finished one's earlier state); a DroQ planner's
checkpoint is refused in one line."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hilma.errors import HilmaUserError
from hilma.eval.cli_eval import evaluate_cli
from hilma.eval.policy_ref import resolve_planner_ref
from hilma.learn.ppo import checkpoints
from hilma.store import ArtifactStore, pretrained_dir

DRIBBLE = pretrained_dir("dribble")
ROW = ("ball_vel_rmse_m_s", "direction_error_deg", "robot_heading_error_deg", "robot_ball_dist_mean_m", "falls")


def _row(out: dict) -> tuple:
    (result,) = out["results"]
    return tuple(result[k] for k in ROW)


def _unfinished_copy(tmp_path: Path, job: Path, checkpoint: str) -> Path:
    """A job folder as a training leaves it before its end: its spec and one checkpoint, no result."""
    folder = tmp_path / "jobs" / job.name
    (folder / "checkpoints").mkdir(parents=True)
    shutil.copy(job / "spec.json", folder / "spec.json")
    shutil.copy(job / "checkpoints" / checkpoint, folder / "checkpoints" / checkpoint)
    return folder


def test_a_finished_jobs_last_checkpoint_evaluates_as_its_exported_policy(tmp_path):
    last = checkpoints(DRIBBLE / "checkpoints")[0]
    shipped = evaluate_cli("dribble-tracking", ["pretrained:dribble"], tmp_path, smoke=True)
    from_checkpoint = evaluate_cli("dribble-tracking", [str(last)], tmp_path, smoke=True)
    assert _row(from_checkpoint) == _row(shipped)
    assert from_checkpoint["results"][0]["checkpoint"] == str(last.resolve())
    assert "checkpoint" not in shipped["results"][0]


def test_an_unfinished_jobs_checkpoint_evaluates_with_its_controller_found_by_hash(tmp_path):
    earlier = checkpoints(DRIBBLE / "checkpoints")[-1]
    folder = _unfinished_copy(tmp_path, DRIBBLE, earlier.name)
    store = ArtifactStore(tmp_path)
    with pytest.raises(HilmaUserError, match=r"no completed job .*its latest checkpoint evaluates: .*model_"):
        resolve_planner_ref(str(folder), store, task="dribble")
    res = resolve_planner_ref(str(folder / "checkpoints" / earlier.name), store, task="dribble")
    shipped = resolve_planner_ref("pretrained:dribble", store)
    assert res.status == "checkpoint" and res.hash == shipped.hash and res.controller_hash == shipped.controller_hash
    out = evaluate_cli("dribble-tracking", [str(folder / "checkpoints" / earlier.name)], tmp_path, smoke=True)
    assert out["results"][0]["attempts"] == 1 and out["results"][0]["ball_vel_rmse_m_s"] >= 0


def test_a_droq_planners_checkpoint_is_refused_in_one_line(tmp_path):
    folder = tmp_path / "jobs" / "droq"
    (folder / "checkpoints").mkdir(parents=True)
    shutil.copy(pretrained_dir("navload_base") / "spec.json", folder / "spec.json")
    (folder / "checkpoints" / "planner.pt").write_bytes(b"")
    with pytest.raises(HilmaUserError) as err:
        resolve_planner_ref(str(folder / "checkpoints" / "planner.pt"), ArtifactStore(tmp_path), task="navload")
    assert len(err.value.lines) == 1 and "evaluating a droq planner's checkpoint is not implemented" in str(err.value)


def test_a_controllers_checkpoint_is_not_a_planner(tmp_path):
    ckpt = sorted((pretrained_dir("go1_trot") / "checkpoints").glob("*.pt"))[-1]
    with pytest.raises(HilmaUserError, match="not a trained planner .*a checkpoint of a train_controller job"):
        resolve_planner_ref(str(ckpt), ArtifactStore(tmp_path), task="dribble")
