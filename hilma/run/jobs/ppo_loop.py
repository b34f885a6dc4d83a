"""rsl-rl's learn() over a job's iteration budget: a progress bar, a line and progress.json at every checkpoint,
a wall-time budget that stops from the checkpoint hook, and a budget extension that continues the furthest
checkpoint of a job that differs only in its budget. Shared by the PPO job kinds (controller, baselines, the
Dribble planner)."""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path
from typing import Any, Callable

import torch

from hilma.errors import HilmaUserError
from hilma.learn.ppo import HilmaOnPolicyRunner, StopTraining, latest_checkpoint, load_latest_checkpoint, train_config
from hilma.run.context import JobContext
from hilma.spec.hashing import lineage_hash
from hilma.store import CHECKPOINT_DIR, pretrained_dirs, read_job_spec
from hilma.storage import atomic_write_bytes, atomic_write_json, load_checkpoint, read_json

PROGRESS_FILE = "progress.json"  # training wall time so far, and where a budget extension continued from


def _iterations_done(checkpoint: Path) -> int | None:
    """Iterations done in another job's checkpoint; None if it is not readable (not a base to continue)."""
    try:
        state = load_checkpoint(checkpoint)
        return int(state.get("iterations_done", state["iter"]))  # a legacy ppo.pt's "iter" counts them
    except (HilmaUserError, KeyError, TypeError, ValueError, AttributeError):
        return None


def _written_as_read(job_dir: Path, spec) -> bool:
    """Whether a job's spec.json is what its spec reads as now. A field added since with a default it was not
    trained under (not an added_field) reads back at that default: the job would pass for one of the new lineage."""
    return read_json(job_dir / "spec.json") == spec.dump()


def continue_from_lineage(ctx: JobContext, target_iterations: int) -> str | None:
    """Copy the furthest checkpoint (<= target) of a job of the same kind and lineage (the same spec but its
    budget's duration fields: hilma.spec.hashing.lineage_hash) into this job; that job's folder or None."""
    mine = lineage_hash(ctx.spec)
    best: tuple[int, Path, Path] | None = None
    for d in [*ctx.store.root.glob("jobs/*"), *pretrained_dirs()]:
        ckpt = latest_checkpoint(d / CHECKPOINT_DIR)
        if d == ctx.dir or ckpt is None or not (d / "spec.json").exists():
            continue
        try:
            spec = read_job_spec(d)
        except Exception:  # another hilma version's job: not of this lineage
            continue
        if spec.kind != ctx.spec.kind or lineage_hash(spec) != mine or not _written_as_read(d, spec):
            continue
        it = _iterations_done(ckpt)
        if it is None:
            ctx.log(f"{ckpt}: not a readable checkpoint; not continuing from it")
            continue
        if it <= target_iterations and (best is None or it > best[0]):
            best = (it, d, ckpt)
    if best is None:
        return None
    it, d, ckpt = best
    # atomically: a copy cut short would be this job's latest checkpoint, unreadable
    atomic_write_bytes(ctx.checkpoint_dir / ckpt.name, ckpt.read_bytes())
    progress = read_json(d / PROGRESS_FILE) or {"wall_s": 0.0}
    atomic_write_json(ctx.dir / PROGRESS_FILE, {**progress, "continued_from": d.name, "continued_at": it})
    ctx.log(f"continuing job {d.name} (same spec but its budget) from iteration {it}")
    return d.name


def job_train_config(ctx: JobContext) -> dict[str, Any]:
    """train_config for the job's stage (its PPO algorithm, checkpoint cadence, critic), its MLflow run, seed and
    CPUs."""
    stage = ctx.stage
    return train_config(stage.algorithm, stage.budget.checkpoint_every, stage.observation.privileged_critic,
                        tracking_uri=ctx.run.tracking_uri if ctx.run else "", run_id=ctx.run.run_id if ctx.run else "",
                        seed=ctx.seed, num_cpus=ctx.num_cpus)


def runner_and_checkpoint(ctx: JobContext, env, cfg: dict) -> tuple[HilmaOnPolicyRunner, tuple[Path, dict] | None,
                                                                      Path]:
    """rsl-rl's runner over `env` (its console output in the job's rsl_rl.log), and the checkpoint to resume: the
    job's own latest, else its lineage's furthest (a longer budget: continue_from_lineage). Returns (runner,
    (path, state) or None, the rsl_rl.log path)."""
    rsl_log = ctx.dir / "rsl_rl.log"
    with open(rsl_log, "a") as log_file, contextlib.redirect_stdout(log_file):
        runner = HilmaOnPolicyRunner(env, cfg, log_dir=str(ctx.checkpoint_dir), device="cpu")
    found = load_latest_checkpoint(ctx.checkpoint_dir, ctx.log)
    if found is None and continue_from_lineage(ctx, ctx.stage.budget.iterations or 1):
        found = load_latest_checkpoint(ctx.checkpoint_dir, ctx.log)
    return runner, found, rsl_log


def resume(ctx: JobContext, runner: HilmaOnPolicyRunner, found: tuple[Path, dict] | None) -> dict:
    """Restore the runner from a checkpoint (path, state) found for the job, or start afresh (None); tell the
    job's MLflow run where its curve goes on. Returns the job's progress record (training wall time so far:
    it belongs to the checkpoint, so none means from scratch)."""
    progress_path = ctx.dir / PROGRESS_FILE
    progress = (read_json(progress_path) if found is not None else None) or {"wall_s": 0.0}
    if found is None:
        ctx.resumed_at(None)
        return progress
    path, state = found
    runner.load_state(state, log=lambda line: ctx.log(f"{path.name}: {line}"))
    ctx.log(f"resuming from {path.name} at iteration {runner.current_learning_iteration}")
    # iterations 0..done-1 are logged (at steps 0..done-1) in the run; a killed attempt's later ones go
    ctx.resumed_at(runner.current_learning_iteration - 1, state.get("logged_time_s"))
    return progress


def learn_to_budget(ctx: JobContext, runner: HilmaOnPolicyRunner, total: int, samples_per_it: int,
                    progress: dict, progress_path: Path, max_wall_s: float | None,
                    stats_line: Callable[[dict, int], str], rsl_log: Path) -> str:
    """Train from the runner's current iteration to `total`; returns what stopped it ("iterations" or
    "max_wall_s"). `stats_line(last metrics, iterations done)` is the job's own figures for its log line."""
    clock = {"t": time.time(), "it": runner.current_learning_iteration}
    job_out = sys.stdout  # rsl-rl's console output goes to rsl_rl.log below; the job's own lines go to both

    def on_checkpoint(done: int) -> None:  # every save_interval iterations (rsl-rl's own cadence) and at the end
        now = time.time()
        progress["wall_s"] += now - clock["t"]
        atomic_write_json(progress_path, progress)
        last = runner.logger.writer.last if runner.logger.writer is not None else {}
        rate = max(done - clock["it"], 0) * samples_per_it / max(now - clock["t"], 1e-9)
        repeated = clock.get("logged") == done  # the last save_interval's checkpoint is saved again at the end
        clock.update(t=now, it=done, logged=done)
        line = (f"it {done}/{total}  {stats_line(last, done)}  "
                f"{rate:,.0f} samples/s  ETA {(total - done) * samples_per_it / max(rate, 1e-9) / 60:.1f} min")
        if not repeated:
            ctx.log(line)  # into rsl_rl.log, beside rsl-rl's iteration it follows
            with contextlib.redirect_stdout(job_out):
                ctx.log(line)  # and where `hilma run` shows it
        if max_wall_s and progress["wall_s"] >= max_wall_s and done < total:
            raise StopTraining

    runner.on_checkpoint = on_checkpoint
    start = runner.current_learning_iteration
    bar = ctx.progress(total, "iterations", start=min(start, total), what="PPO")
    log_iteration = runner.logger.log

    def log_and_count(*args, **kwargs):  # rsl-rl logs once per iteration: the bar counts them
        log_iteration(*args, **kwargs)
        bar.set(min(int(kwargs.get("it", runner.current_learning_iteration)) + 1, total))

    runner.logger.log = log_and_count
    stopped_by = "iterations"
    if start < total:
        with open(rsl_log, "a") as log_file, contextlib.redirect_stdout(log_file):
            try:
                runner.learn(total - start, init_at_random_ep_len=start == 0)
            except StopTraining:
                stopped_by = "max_wall_s"
                runner.current_learning_iteration += 1  # the checkpoint just written holds this many
                runner.logger.stop_logging_writer()
            else:
                runner.current_learning_iteration += 1  # learn() leaves it at the last (0-based) iteration
    bar.close()
    return stopped_by


def train_and_export(ctx: JobContext, runner: HilmaOnPolicyRunner, found: tuple[Path, dict] | None, total: int,
                     samples_per_it: int, max_wall_s: float | None, stats_line: Callable[[dict, int], str],
                     rsl_log: Path, contract: dict) -> dict:
    """Resume (or start), train to the budget, export the actor (TorchScript, ONNX, `contract`) and its weights, and
    the critic's weights (a later stage's init_actor starts from both).
    Returns what the job's result reports: iterations, samples, wall time, what stopped it, the exported files,
    the last logged metrics, and the progress record."""
    from hilma.learn.controller_policy import ACTOR_FILE, CRITIC_FILE
    from hilma.learn.export import export_actor

    progress_path = ctx.dir / PROGRESS_FILE
    progress = resume(ctx, runner, found)
    stopped_by = learn_to_budget(ctx, runner, total, samples_per_it, progress, progress_path, max_wall_s,
                                 stats_line, rsl_log)
    it = runner.current_learning_iteration
    actor = runner.alg.get_policy()
    exported = export_actor(actor, ctx.dir / "policy", contract)
    torch.save({"actor_state_dict": actor.state_dict()}, ctx.dir / ACTOR_FILE)
    torch.save({"critic_state_dict": runner.alg.save()["critic_state_dict"]}, ctx.dir / CRITIC_FILE)
    last = dict(runner.logger.writer.last) if runner.logger.writer is not None else {}
    return {"iterations": it, "samples": it * samples_per_it, "train_wall_s": round(progress["wall_s"], 1),
            "stopped_by": stopped_by, "policy": {k: f"policy/{v}" for k, v in exported.items()},
            "last": last, "progress": progress}
