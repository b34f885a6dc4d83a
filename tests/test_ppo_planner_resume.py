"""A PPO planner job (Dribble's MLP, StepOStone's recurrent depth model) killed (SIGKILL, in a subprocess) right
after a checkpoint and resumed ends bit-identical to the same job run straight through: weights (the CNN and GRU
too), optimizer, the env's state (its state_dict: Dribble's commands, drag and perturbation timers, StepOStone's
courses written back into each env's model, and the controller env's), the logger's episode buffers
(tests/test_exact_resume.py's method)."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from conftest import ROOT, SPECS
from hilma.compile import compile_experiment
from hilma.run.context import JobContext
from hilma.spec.catalog import load_experiment
from hilma.store import ArtifactStore
from hilma.storage import atomic_write_json
from test_exact_resume import same, weights

SETS = ["budget.num_envs=2", "budget.iterations=5", "budget.checkpoint_every=1", "algorithm.num_steps_per_env=6",
        "algorithm.num_mini_batches=2", "task.episode_length_s=1.5"]
KILL_AT = 3  # iterations done in model_2.pt; the resumed job runs the last 2


@dataclass(frozen=True)
class Task:
    spec: str
    stage: str
    jobs: str  # the task's job module
    episode_prefix: str
    sets: tuple[str, ...]  # short episodes: every timer of the task fires within the job


TASKS = {
    # commands, drag draws and frequent perturbations
    "dribble": Task("dribble.yaml", "dribble_planner", "hilma.run.jobs.dribble", "Episode_Dribble/",
                    ("task.command_resample_s=0.6", "task.drag_resample_s=0.7", "task.kick_prob=0.05",
                     "task.replace_prob=0.02")),
    # new courses drawn within the job
    "stepostone": Task("stepostone.yaml", "stepostone_planner", "hilma.run.jobs.stepostone", "Episode_StepOStone/",
                       ()),
}


def planner_ctx(task: Task, root: Path, more: list[str] = ()) -> JobContext:
    exp, suites = load_experiment(SPECS / task.spec, [f"stages.{task.stage}.{s}" for s in [*SETS, *task.sets, *more]])
    graph = compile_experiment(exp, suites)
    job = graph.job(task.stage)
    controller = ArtifactStore(root).result(graph.job("controller").hash)  # pretrained:go1_trot
    assert controller is not None
    d = ArtifactStore(root).job_dir(job.hash)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_json(d / "spec.json", job.spec.dump())  # as the runner writes it (a lineage is found by it)
    return JobContext(job=job, dir=d, inputs={"controller": controller}, run=None, num_cpus=2)


def run_planner_job(task: Task, ctx: JobContext) -> dict:
    return importlib.import_module(task.jobs).run_planner_job(ctx)


def _interrupted(task: Task, root: Path) -> None:
    from hilma.learn.ppo import HilmaOnPolicyRunner

    save = HilmaOnPolicyRunner.save

    def save_then_die(self, path, infos=None):
        save(self, path, infos)
        if self.current_learning_iteration + 1 == KILL_AT:
            os.kill(os.getpid(), signal.SIGKILL)

    HilmaOnPolicyRunner.save = save_then_die
    run_planner_job(task, planner_ctx(task, root))
    raise SystemExit("the job ended without reaching its kill point")


@pytest.mark.parametrize("name", sorted(TASKS))
def test_killed_ppo_planner_job_resumes_bit_identical(tmp_path, capsys, name):
    from hilma.learn.controller_policy import ACTOR_FILE
    from hilma.learn.ppo import latest_checkpoint

    task = TASKS[name]
    straight_ctx = planner_ctx(task, tmp_path / "straight")
    straight = run_planner_job(task, straight_ctx)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    out = subprocess.run([sys.executable, __file__, name, str(tmp_path / "killed"), str(torch.get_num_threads())],
                         capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert out.returncode == -signal.SIGKILL, out.stdout[-3000:] + out.stderr[-3000:]
    ctx = planner_ctx(task, tmp_path / "killed")
    assert latest_checkpoint(ctx.checkpoint_dir).name == f"model_{KILL_AT - 1}.pt"
    assert not (ctx.dir / ACTOR_FILE).exists()
    capsys.readouterr()
    resumed = run_planner_job(task, ctx)
    assert f"resuming from model_{KILL_AT - 1}.pt at iteration {KILL_AT}" in capsys.readouterr().out
    assert resumed["iterations"] == straight["iterations"] == 5
    assert same(weights(ctx.dir / ACTOR_FILE), weights(straight_ctx.dir / ACTOR_FILE)) == []
    assert same(weights(ctx.checkpoint_dir / "model_4.pt"), weights(straight_ctx.checkpoint_dir / "model_4.pt")) == []
    assert resumed["train_metrics"] == straight["train_metrics"]  # episodes ended, and their logs came back too
    assert any(k.startswith(task.episode_prefix) for k in straight["train_metrics"])


def test_a_longer_budget_continues_the_shorter_job(tmp_path, capsys):
    """The same Dribble planner with more iterations (another hash, the same lineage) continues the furthest
    checkpoint of the shorter job under this root instead of starting over, as a controller job does."""
    task = TASKS["dribble"]
    root = tmp_path / "art"
    short = run_planner_job(task, planner_ctx(task, root, ["budget.iterations=2"]))
    capsys.readouterr()
    ctx = planner_ctx(task, root, ["budget.iterations=3"])
    longer = run_planner_job(task, ctx)
    out = capsys.readouterr().out
    shorter_dir = planner_ctx(task, root, ["budget.iterations=2"]).dir.name
    assert f"continuing job {shorter_dir}" in out and "from iteration 2" in out
    assert short["iterations"] == 2 and longer["iterations"] == 3


def test_a_job_written_before_a_field_existed_is_not_of_the_lineage(tmp_path, capsys):
    """A shorter job whose spec.json lacks a field the task has now (a field added since, not an added_field) was
    not trained with that field's default: a longer budget does not continue it but starts over."""
    from hilma.storage import read_json

    task = TASKS["dribble"]
    root = tmp_path / "art"
    short_ctx = planner_ctx(task, root, ["budget.iterations=2"])
    run_planner_job(task, short_ctx)
    stored = read_json(short_ctx.dir / "spec.json")
    del stored["stage"]["task"]["lose_ball_m"]  # as if written before the field existed
    atomic_write_json(short_ctx.dir / "spec.json", stored)
    capsys.readouterr()
    longer = run_planner_job(task, planner_ctx(task, root, ["budget.iterations=3"]))
    assert "continuing job" not in capsys.readouterr().out and longer["iterations"] == 3


if __name__ == "__main__":  # python tests/test_ppo_planner_resume.py TASK ROOT TORCH_THREADS
    torch.set_num_threads(int(sys.argv[3]))  # the parent's: the same arithmetic as its straight run
    _interrupted(TASKS[sys.argv[1]], Path(sys.argv[2]))
