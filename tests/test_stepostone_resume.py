"""A StepOStone PPO planner job (the recurrent depth model) killed (SIGKILL, in a subprocess) right after a checkpoint and resumed ends
bit-identical to the same job run straight through: weights (the CNN and GRU too), optimizer, the env's state
(StepOStoneEnv.state_dict: its courses written back into each env's model, and its controller env's), the logger's
episode buffers (tests/test_exact_resume.py's method)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import torch

from conftest import ROOT, SPECS
from hilma.compile import compile_experiment
from hilma.run.context import JobContext
from hilma.spec.catalog import load_experiment
from hilma.store import ArtifactStore
from hilma.storage import atomic_write_json
from test_exact_resume import same, weights

# Short episodes: new courses are drawn within the job.
SETS = ["budget.num_envs=2", "budget.iterations=5", "budget.checkpoint_every=1", "algorithm.num_steps_per_env=6",
        "algorithm.num_mini_batches=2", "task.episode_length_s=1.5"]
KILL_AT = 3  # iterations done in model_2.pt; the resumed job runs the last 2


def planner_ctx(root: Path, more: list[str] = ()) -> JobContext:
    exp, suites = load_experiment(SPECS / "stepostone.yaml", [f"stages.stepostone_planner.{s}" for s in [*SETS, *more]])
    graph = compile_experiment(exp, suites)
    job = graph.job("stepostone_planner")
    controller = ArtifactStore(root).result(graph.job("controller").hash)  # pretrained:go1_trot
    assert controller is not None
    d = ArtifactStore(root).job_dir(job.hash)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_json(d / "spec.json", job.spec.dump())  # as the runner writes it (a lineage is found by it)
    return JobContext(job=job, dir=d, inputs={"controller": controller}, run=None, num_cpus=2)


def _interrupted(root: Path) -> None:
    from hilma.learn.ppo import HilmaOnPolicyRunner
    from hilma.run.jobs.stepostone import run_planner_job

    save = HilmaOnPolicyRunner.save

    def save_then_die(self, path, infos=None):
        save(self, path, infos)
        if self.current_learning_iteration + 1 == KILL_AT:
            os.kill(os.getpid(), signal.SIGKILL)

    HilmaOnPolicyRunner.save = save_then_die
    run_planner_job(planner_ctx(root))
    raise SystemExit("the job ended without reaching its kill point")


def test_killed_stepostone_planner_job_resumes_bit_identical(tmp_path, capsys):
    from hilma.learn.controller_policy import ACTOR_FILE
    from hilma.learn.ppo import latest_checkpoint
    from hilma.run.jobs.stepostone import run_planner_job

    straight_ctx = planner_ctx(tmp_path / "straight")
    straight = run_planner_job(straight_ctx)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    out = subprocess.run([sys.executable, __file__, str(tmp_path / "killed"), str(torch.get_num_threads())],
                         capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert out.returncode == -signal.SIGKILL, out.stdout[-3000:] + out.stderr[-3000:]
    ctx = planner_ctx(tmp_path / "killed")
    assert latest_checkpoint(ctx.checkpoint_dir).name == f"model_{KILL_AT - 1}.pt"
    assert not (ctx.dir / ACTOR_FILE).exists()
    capsys.readouterr()
    resumed = run_planner_job(ctx)
    assert f"resuming from model_{KILL_AT - 1}.pt at iteration {KILL_AT}" in capsys.readouterr().out
    assert resumed["iterations"] == straight["iterations"] == 5
    assert same(weights(ctx.dir / ACTOR_FILE), weights(straight_ctx.dir / ACTOR_FILE)) == []
    assert same(weights(ctx.checkpoint_dir / "model_4.pt"), weights(straight_ctx.checkpoint_dir / "model_4.pt")) == []
    assert resumed["train_metrics"] == straight["train_metrics"]  # episodes ended, and their logs came back too
    assert any(k.startswith("Episode_StepOStone/") for k in straight["train_metrics"])


if __name__ == "__main__":  # python tests/test_stepostone_resume.py ROOT TORCH_THREADS
    torch.set_num_threads(int(sys.argv[2]))  # the parent's: the same arithmetic as its straight run
    _interrupted(Path(sys.argv[1]))
