"""Exact resume: a job killed (SIGKILL, in a subprocess) right after a checkpoint and resumed ends bit-identical
to the same job run straight through: controller PPO, the DroQ planner (in process and with its env in a
SubprocEnv) and collection. Also the env-level state round trip, and older checkpoints without the env state."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import ROOT, SPECS
from hilma.compile import compile_experiment
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.run.context import JobContext
from hilma.spec.catalog import load_experiment
from hilma.store import ArtifactStore, pretrained_dir, read_result
from hilma.storage import load_checkpoint

# ---------------------------------------------------------------- comparison helpers


def same(a, b, path: str = "") -> list[str]:
    """Where two (nested) states differ, bit for bit (NaNs equal); [] when they are the same."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        if not (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor)):
            return [f"{path}: {type(a).__name__} vs {type(b).__name__}"]
        a, b = a.detach().numpy(), b.detach().numpy()
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype != b.dtype or a.shape != b.shape:
            return [f"{path}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"]
        eq = np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
        return [] if eq else [f"{path}: differs (max |diff| {np.nanmax(np.abs(a.astype(float) - b)):.3g})"]
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in same(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} vs {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in same(x, y, f"{path}[{i}]")]
    if isinstance(a, np.random.Generator):
        return same(a.bit_generator.state, b.bit_generator.state, path)
    if a is None or isinstance(a, (bool, int, float, str, np.number)):
        return [] if (a == b or (a != a and b != b)) else [f"{path}: {a!r} vs {b!r}"]
    return []  # other objects (models, configs, thread pools) are compared where they matter


def object_state(obj, skip=()) -> dict:
    """An object's plain attributes (arrays, numbers, containers, generators), for `same`."""
    return {k: v for k, v in vars(obj).items() if k not in skip}


def model_arrays(model) -> dict:
    """Every numpy array of an MjModel (the randomized parameters and what mj_setConst derives from them)."""
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    return out


def weights(path: Path) -> dict:
    """A checkpoint's contents less the wall-clock times in it (the rest must match bit for bit)."""
    state = load_checkpoint(path)
    if isinstance(state, dict):
        state.pop("wall_s", None)
        state.pop("logged_time_s", None)  # the `*/time` axis: wall-clock seconds
        if isinstance(state.get("logger_state"), dict):
            state["logger_state"].pop("tot_time", None)
    return state


# ---------------------------------------------------------------- the env's state round trip


def _controller_env(seed: int, explicit_pd: bool) -> ControllerEnv:
    from hilma.spec.experiment import ControllerStage
    from hilma.spec.gait import GaitSpec
    from hilma.spec.randomization import RandomizationSpec
    from hilma.spec.residual import ResidualSpec
    from hilma.spec.robot import RobotSpec
    from hilma.spec.sim import SimSpec

    stage = ControllerStage(name="c")
    # pushes and goal resampling every few steps, randomized latency: every timer fires within the test
    rand = RandomizationSpec.model_validate({
        "dynamics": {"push_interval_s": 0.1, "latency_s": [0.0, 0.01]},
        "task": {"resample_interval_s": 0.15}})
    extra = dict(explicit_pd=True, zero_torque_speed_rad_s=(30.0,) * 12, latency_s=0.01) if explicit_pd else {}
    sim = SimSpec(threads=2)
    return ControllerEnv(ControllerEnvConfig(RobotSpec(), sim, GaitSpec(), ResidualSpec(), stage.task,
                                             stage.observation, rand, num_envs=4, seed=seed, **extra))


ENV_SKIP = ("cfg", "model", "sim", "index", "actor_layout", "priv_layout", "extras", "_reward_terms")
SIM_SKIP = ("models", "_rollout", "_thread_data", "_scratch", "_buffers", "_step_controls")


def _env_diff(a: ControllerEnv, b: ControllerEnv) -> list[str]:
    diff = same(object_state(a, ENV_SKIP), object_state(b, ENV_SKIP), "env")
    diff += same(object_state(a.sim, SIM_SKIP), object_state(b.sim, SIM_SKIP), "sim")
    for i, (ma, mb) in enumerate(zip(a.sim.models, b.sim.models)):
        diff += same(model_arrays(ma), model_arrays(mb), f"model[{i}]")
    return diff


@pytest.mark.parametrize("explicit_pd", [False, True], ids=["position", "explicit_pd"])
def test_controller_env_state_round_trip_is_exact(tmp_path, explicit_pd):
    """An env restored from state_dict() (through a weights_only file) is the env it was saved from, and both
    go on identically: every attribute, every per-env model array, every observation and reward."""
    g = torch.Generator().manual_seed(0)
    actions = [torch.randn(4, 12, generator=g) * 2 for _ in range(60)]
    env = _controller_env(0, explicit_pd)
    for a in actions[:30]:
        env.step(a)
    torch.save(env.state_dict(), tmp_path / "env.pt")
    other = _controller_env(1, explicit_pd)  # another seed: its own draws until the state arrives
    assert _env_diff(env, other)
    other.load_state_dict(torch.load(tmp_path / "env.pt", weights_only=True))
    assert _env_diff(env, other) == []
    assert same(env.get_observations().to_dict(), other.get_observations().to_dict()) == []
    resets = 0
    for a in actions[30:]:
        out_a, out_b = env.step(a), other.step(a)
        assert same(out_a[:3], out_b[:3]) == []
        assert same(out_a[3]["time_outs"], out_b[3]["time_outs"]) == []
        resets += int(out_a[2].sum())
    assert _env_diff(env, other) == []
    assert resets > 0  # the steps after the restore went through resets too
    env.sim.close(), other.sim.close()


def test_a_wrong_env_state_is_refused():
    env = _controller_env(0, False)
    state = env.state_dict()
    small = ControllerEnv(ControllerEnvConfig(**{**vars(env.cfg), "num_envs": 2}))
    with pytest.raises(ValueError, match="4 envs"):
        small.load_state_dict(state)
    env.sim.close(), small.sim.close()


# ---------------------------------------------------------------- jobs, and their interrupted halves

CONTROLLER_SETS = ["budget.num_envs=8", "algorithm.num_steps_per_env=8", "budget.iterations=8",
                   "budget.checkpoint_every=2", "eval_suite=null",
                   # pushes and goal resampling within the 64 steps of the job
                   "randomization.dynamics.push_interval_s=0.2", "randomization.task.resample_interval_s=0.3"]
CONTROLLER_KILL_AT = 5  # iterations done in model_4.pt; the resumed job runs the last 3
PLANNER_SETS = ["budget.num_envs=2", "budget.env_steps=24", "budget.checkpoint_every=8", "algorithm.warmup_steps=12",
                "algorithm.batch_size=16", "algorithm.utd_ratio=2", "task.episode_length_s=1.5"]
PLANNER_KILL_AT = 8  # planner steps: still in the random warm-up, mid-episode
COLLECT_TRANSITIONS, COLLECT_KILL_AT = 64, 32


def controller_ctx(root: Path) -> JobContext:
    exp, suites = load_experiment(SPECS / "controller" / "go1_trot.yaml",
                                  [f"stages.controller.{s}" for s in CONTROLLER_SETS])
    job = compile_experiment(exp, suites).job("controller")
    return JobContext(job=job, dir=_job_dir(root, job), inputs={}, run=None)


def planner_ctx(root: Path, cpus: int) -> JobContext:
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [f"stages.base_planner.{s}" for s in PLANNER_SETS])
    graph = compile_experiment(exp, suites)
    job = graph.job("base_planner")
    controller = ArtifactStore(root).result(graph.job("controller").hash)  # pretrained:go1_trot
    assert controller is not None
    return JobContext(job=job, dir=_job_dir(root, job), inputs={"controller": controller},
                      run=None, num_cpus=cpus)


def collect_ctx(root: Path) -> JobContext:
    # the real-like target domain: explicit PD, motor limits, action latency, position noise, carried warmstart
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [f"stages.collect.transitions={COLLECT_TRANSITIONS}"])
    job = compile_experiment(exp, suites).job("collect")
    base = read_result(pretrained_dir("navload_base"))  # the shipped base, whatever the spec's base is now
    assert base is not None
    return JobContext(job=job, dir=_job_dir(root, job), inputs={"base_planner": base}, run=None)


def _job_dir(root: Path, job) -> Path:
    d = ArtifactStore(root).job_dir(job.hash)
    d.mkdir(parents=True, exist_ok=True)
    return d


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _interrupted(kind: str, root: Path, cpus: int) -> None:
    """Run the job and SIGKILL this process right after the checkpoint at the kill point (the subprocess half)."""
    import hilma.run.jobs.navload as navload

    if kind == "controller":
        from hilma.learn.ppo import HilmaOnPolicyRunner
        from hilma.run.jobs.controller import run_controller_job

        save = HilmaOnPolicyRunner.save

        def save_then_die(self, path, infos=None):
            save(self, path, infos)
            if self.current_learning_iteration + 1 == CONTROLLER_KILL_AT:
                _die()

        HilmaOnPolicyRunner.save = save_then_die
        run_controller_job(controller_ctx(root))
    else:
        write = navload.atomic_torch_save

        def write_then_die(obj, path):
            write(obj, path)
            if kind == "planner" and Path(path).name == "planner.pt" and int(obj["step"]) == PLANNER_KILL_AT:
                _die()
            if kind == "collect" and Path(path).name == "collect.pt" and int(obj["buffer"]["size"]) == COLLECT_KILL_AT:
                _die()

        navload.atomic_torch_save = write_then_die
        if kind == "planner":
            navload.run_planner_job(planner_ctx(root, cpus))
        else:
            navload.COLLECT_CHECKPOINT_EVERY = 16  # checkpoints at 16, 32, 48 transitions
            navload.run_collect_job(collect_ctx(root))
    raise SystemExit("the job ended without reaching its kill point")


def run_interrupted(kind: str, root: Path, cpus: int = 1) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    out = subprocess.run([sys.executable, __file__, kind, str(root), str(cpus), str(torch.get_num_threads())],
                         capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert out.returncode == -signal.SIGKILL, out.stdout[-3000:] + out.stderr[-3000:]


def _drop(path: Path, key: str) -> None:
    """Turn a checkpoint into an older one, written before `key` was kept."""
    state = torch.load(path, weights_only=True)
    state.pop(key)
    torch.save(state, path)


# ---------------------------------------------------------------- 1. controller PPO


def test_killed_controller_job_resumes_bit_identical(tmp_path, capsys):
    from hilma.learn.controller_policy import ACTOR_FILE
    from hilma.learn.ppo import latest_checkpoint
    from hilma.run.jobs.controller import run_controller_job

    straight_ctx = controller_ctx(tmp_path / "straight")
    straight = run_controller_job(straight_ctx)
    run_interrupted("controller", tmp_path / "killed")
    ctx = controller_ctx(tmp_path / "killed")
    assert latest_checkpoint(ctx.checkpoint_dir).name == f"model_{CONTROLLER_KILL_AT - 1}.pt"
    assert not (ctx.dir / ACTOR_FILE).exists()
    old = tmp_path / "old" / "jobs" / ctx.job.hash
    shutil.copytree(ctx.dir, old)
    capsys.readouterr()
    resumed = run_controller_job(ctx)
    assert f"resuming from model_{CONTROLLER_KILL_AT - 1}.pt at iteration {CONTROLLER_KILL_AT}" in capsys.readouterr().out
    assert resumed["iterations"] == straight["iterations"] == 8
    assert same(weights(ctx.dir / ACTOR_FILE), weights(straight_ctx.dir / ACTOR_FILE)) == []
    final = "model_7.pt"
    assert same(weights(ctx.checkpoint_dir / final), weights(straight_ctx.checkpoint_dir / final)) == []
    assert resumed["train_metrics"] == straight["train_metrics"]  # the logger's episode buffers came back too
    assert resumed["nan_resets"] == straight["nan_resets"]

    # A checkpoint from before the env state was kept still resumes, saying so in one line.
    _drop(old / "checkpoints" / f"model_{CONTROLLER_KILL_AT - 1}.pt", "env_state")
    older = run_controller_job(JobContext(job=ctx.job, dir=old, inputs={}, run=None))
    out = capsys.readouterr().out
    assert older["iterations"] == 8
    assert out.count("resumes without the env state") == 1, out


# ---------------------------------------------------------------- 2. DroQ planner


@pytest.mark.parametrize("cpus", [1, 2], ids=["in_process", "subproc_env"])
def test_killed_planner_job_resumes_bit_identical(tmp_path, capsys, cpus):
    from hilma.run.jobs.navload import PLANNER_FILE, run_planner_job

    straight_ctx = planner_ctx(tmp_path / "straight", cpus)
    straight = run_planner_job(straight_ctx)
    run_interrupted("planner", tmp_path / "killed", cpus)
    ctx = planner_ctx(tmp_path / "killed", cpus)
    assert int(load_checkpoint(ctx.checkpoint_dir / "planner.pt")["step"]) == PLANNER_KILL_AT
    old = tmp_path / "old" / "jobs" / ctx.job.hash
    if cpus == 1:
        shutil.copytree(ctx.dir, old)
    capsys.readouterr()
    resumed = run_planner_job(ctx)
    assert f"resuming from checkpoint at step {PLANNER_KILL_AT}" in capsys.readouterr().out
    assert straight["episodes"] > 0 and resumed["episodes"] == straight["episodes"]
    assert resumed["train_success_rate"] == straight["train_success_rate"]
    assert same(weights(ctx.dir / PLANNER_FILE), weights(straight_ctx.dir / PLANNER_FILE)) == []
    assert same(weights(ctx.checkpoint_dir / "planner.pt"), weights(straight_ctx.checkpoint_dir / "planner.pt")) == []

    if cpus == 2:
        return  # an older checkpoint takes the same path with its env in a child process
    _drop(old / "checkpoints" / "planner.pt", "loop")
    older = run_planner_job(JobContext(job=ctx.job, dir=old, inputs=ctx.inputs, run=None, num_cpus=cpus))
    out = capsys.readouterr().out
    assert older["planner_steps"] == 24
    assert out.count("resumes without the env state") == 1, out


# ---------------------------------------------------------------- 3. collection


def test_killed_collection_resumes_bit_identical(tmp_path, capsys):
    from hilma.run.jobs.navload import PRIOR_FILE, run_collect_job

    straight_ctx = collect_ctx(tmp_path / "straight")
    straight = run_collect_job(straight_ctx)
    run_interrupted("collect", tmp_path / "killed")
    ctx = collect_ctx(tmp_path / "killed")
    assert int(load_checkpoint(ctx.checkpoint_dir / "collect.pt")["buffer"]["size"]) == COLLECT_KILL_AT
    old = tmp_path / "old" / "jobs" / ctx.job.hash
    shutil.copytree(ctx.dir, old)
    capsys.readouterr()
    resumed = run_collect_job(ctx)
    assert f"resuming collection at {COLLECT_KILL_AT} transitions" in capsys.readouterr().out
    assert same(weights(ctx.dir / PRIOR_FILE), weights(straight_ctx.dir / PRIOR_FILE)) == []
    assert {k: resumed[k] for k in ("episodes", "episode_successes", "episode_falls")} == {
        k: straight[k] for k in ("episodes", "episode_successes", "episode_falls")}

    _drop(old / "checkpoints" / "collect.pt", "loop")
    older = run_collect_job(JobContext(job=ctx.job, dir=old, inputs=ctx.inputs, run=None))
    out = capsys.readouterr().out
    assert older["transitions"] == COLLECT_TRANSITIONS
    assert out.count("resumes without the env state") == 1, out


if __name__ == "__main__":  # python tests/test_exact_resume.py KIND ROOT CPUS TORCH_THREADS (see run_interrupted)
    torch.set_num_threads(int(sys.argv[4]))  # the parent's: the same arithmetic as its straight run
    _interrupted(sys.argv[1], Path(sys.argv[2]), int(sys.argv[3]))
