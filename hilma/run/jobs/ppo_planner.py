"""What every PPO planner's jobs do alike (Dribble, StepOStone): check the stage is trainable, train with rsl-rl's
loop and export (run/jobs/ppo_loop.py), and evaluate every policy on the task's suites with a plot, an MLflow child
run per (policy, suite) and the task's tables. A task's job module gives only what is its own."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from hilma.compile.symmetry import planner_action_mirror, planner_critic_mirror, planner_obs_mirror
from hilma.errors import HilmaUserError
from hilma.eval.policy_ref import controller_of, identity_of_job_dir, policy_identity
from hilma.eval.stats import results_csv
from hilma.eval.video.clip import VideoRequest
from hilma.learn.augment import ppo_mirror_augmentation
from hilma.learn.controller_policy import ACTOR_FILE, CRITIC_FILE
from hilma.learn.ppo import latest_checkpoint
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_loop import job_train_config, runner_and_checkpoint, train_and_export
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.store import CHECKPOINT_DIR, read_job_spec
from hilma.storage import atomic_write_bytes, atomic_write_json, load_checkpoint, state_dict_mismatch


def check_trainable(stage, task: str) -> None:
    """A PPO planner trains in the training sim, once per swing phase: anything else is a one-line error."""
    if stage.domain != TRAIN_DOMAIN:
        raise HilmaUserError(f"stage {stage.name}: a {task} planner trains in the training sim (domain: train); "
                             f"{stage.domain!r} is not built for it")
    if stage.planner_interval != "swing_phase":
        raise HilmaUserError(f"stage {stage.name}: planner_interval {stage.planner_interval!r} is not built for "
                             f"{task} planners (built: swing_phase)")


def stats_line(*fields: tuple[str, str]) -> Callable[[dict, int], str]:
    """The progress line of a PPO planner job: reward and episode length, then (label, rsl-rl key) pairs."""
    def line(last: dict, iterations: int) -> str:
        def value(key: str) -> str:
            v = last.get(key)
            return f"{v:.2f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"

        return "  ".join([f"reward {value('Train/mean_reward')}", f"ep_len {value('Train/mean_episode_length')}",
                          *(f"{label} {value(key)}" for label, key in fields)])
    return line


def train_ppo_planner(ctx: JobContext, env, controller, contract: dict[str, Any], stats: Callable[[dict, int], str],
                      episode_prefix: str, adapt_config: Callable[[dict], dict] = lambda cfg: cfg,
                      model_note: str = "") -> dict[str, Any]:
    """rsl-rl PPO on `env` to the stage's iteration budget (resumed from a checkpoint or continued from the
    lineage's), the policy exported with `contract`; the result's common fields. `adapt_config`: the task's change
    to job_train_config's dict (StepOStone's depth actor); `episode_prefix`: its rsl-rl episode metrics (kept);
    `model_note`: what the summary says of the model, if anything."""
    stage = ctx.stage
    budget, alg = stage.budget, stage.algorithm
    if budget.iterations is None:
        raise HilmaUserError(f"stage {stage.name}: a PPO planner's budget is budget.iterations (PPO iterations)")
    cfg = adapt_config(job_train_config(ctx))
    if alg.symmetry is not None:
        cfg = with_symmetry(cfg, ctx)
        ctx.log(f"left-right symmetry in the update: data augmentation {alg.symmetry.data_augmentation}, "
                f"mirror loss weight {alg.symmetry.mirror_loss_coef}")
    runner, found, rsl_log = runner_and_checkpoint(ctx, env, cfg)
    if found is None and stage.init_actor is not None:  # a checkpoint of this job's own holds what it trained since
        init_from_planner(ctx, runner, stage.init_actor)
    samples_per_it = alg.num_steps_per_env * env.num_envs
    done = train_and_export(ctx, runner, found, budget.iterations, samples_per_it, budget.max_wall_s, stats,
                            rsl_log, contract)
    it, last = done["iterations"], done["last"]
    return {
        **{k: done[k] for k in ("iterations", "samples", "train_wall_s", "stopped_by", "policy")},
        "planner_steps": it * alg.num_steps_per_env,
        "train_metrics": {k: v for k, v in last.items() if k.startswith(("Train/", "Episode_Reward/",
                                                                         episode_prefix))},
        "controller_hash": controller.hash, "domain": stage.domain, "artifacts": ["policy"],
        "nan_resets": env.ctrl.nan_resets,
        "summary": f"{it} PPO iterations, {it * samples_per_it:,} planner steps in {stage.domain}"
                   f"{f' ({model_note})' if model_note else ''}, "
                   f"{done['train_wall_s']:.0f} s",
    }


def with_symmetry(cfg: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """train_config's dict with rsl-rl's Symmetry extension (PPOSpec.symmetry) over the planner's mirror: its
    observation ("policy"), its critic's privileged blocks ("privileged") and its action."""
    stage = ctx.stage
    sym = stage.algorithm.symmetry
    groups = {"policy": planner_obs_mirror(stage.task, stage.observation)}
    if stage.observation.privileged_critic:
        groups["privileged"] = planner_critic_mirror(stage.task, stage.observation)
    augment = ppo_mirror_augmentation(groups, planner_action_mirror(ctx.spec.residual, ctx.spec.gait))
    symmetry_cfg = {"data_augmentation_func": augment, "use_data_augmentation": sym.data_augmentation,
                    "use_mirror_loss": sym.mirror_loss_coef > 0, "mirror_loss_coeff": sym.mirror_loss_coef}
    return {**cfg, "algorithm": {**cfg["algorithm"], "symmetry_cfg": symmetry_cfg}}


def init_from_planner(ctx: JobContext, runner, stage_name: str) -> None:
    """Start the runner's actor and critic from PPO planner stage `stage_name`'s final ones (PlannerStage.
    init_actor): its exported policy/actor.pt and policy/critic.pt, or for a job exported before critic.pt existed,
    its last checkpoint. The optimizer, the iteration count and the env start afresh."""
    source = ctx.inputs[stage_name]
    where = f"stages.{ctx.stage.name}.init_actor"
    if (source.path / ACTOR_FILE).exists() and (source.path / CRITIC_FILE).exists():
        files = [source.path / ACTOR_FILE, source.path / CRITIC_FILE]
        state = {**load_checkpoint(files[0]), **load_checkpoint(files[1])}
    else:
        last = latest_checkpoint(source.path / CHECKPOINT_DIR)
        if last is None:
            raise HilmaUserError(f"{where}: {stage_name}'s job ({source.path}) holds neither {CRITIC_FILE} nor a PPO "
                                 f"checkpoint to start from")
        files, state = [last], load_checkpoint(last)
    for part in ("actor", "critic"):
        if f"{part}_state_dict" not in state:
            raise HilmaUserError(f"{where}: {files[-1]} holds no {part}_state_dict (not a PPO planner's)")
        try:
            runner.alg.load({f"{part}_state_dict": state[f"{part}_state_dict"]}, {part: True}, strict=True)
        except RuntimeError as exc:  # another observation layout, action size or network
            raise HilmaUserError(f"{where}: {stage_name}'s {part} does not fit this planner's "
                                 f"({state_dict_mismatch(exc)})") from None
    ctx.log(f"actor and critic initialised from {stage_name}'s {', '.join(f.name for f in files)} ({source.path})")


def evaluate_on_suites(ctx: JobContext, suite_type: type, task: str, training_suite: str, evaluate: Callable,
                       plot_result: Callable, report_table: Callable[[list], str],
                       video_for: Callable[[Path, Any], VideoRequest | None], per_episode_key: str,
                       reference: tuple[str, Callable] | None = None) -> dict[str, Any]:
    """Every policy on every suite the stage names (`domains`: the task's suites, each naming its physics), a plot
    and an MLflow child run per (policy, suite), and the tables. `video_for(path, suite)`: the video asked for
    (at `path`, videos/POLICY_SUITE.mp4 in the job's folder), if any; where offscreen rendering is unavailable the
    job says so in one line and goes on. The per-episode rows (`per_episode_key`) stay in results.json, out of
    result.json. `reference` (NAME, evaluate): a row on every suite after the policies' that needs no policy of
    its own (StepOStone's nominal gait), evaluated with the first policy's job (its controller and task), as
    `evaluate` is, and named in MLflow as that controller."""
    stage = ctx.stage
    suites = []
    for name in stage.domains:
        suite = ctx.spec.suites.get(name)
        if not isinstance(suite, suite_type):
            raise HilmaUserError(f"stage {stage.name}: domains names {name!r}; {task} planners are evaluated on "
                                 f"{task} suites (they name their physics: {training_suite} is the training sim)")
        suites.append(suite)
    rows = [(name, ctx.inputs[name], evaluate, policy_identity(name, ctx.inputs[name].hash,
                                                                read_job_spec(ctx.inputs[name].path, name)))
            for name in stage.policies]
    if reference is not None:
        first = ctx.inputs[stage.policies[0]]
        controller = controller_of(first, ctx.store)
        rows.append((reference[0], first, reference[1], identity_of_job_dir(reference[0], controller)))
    results = []
    for name, inp, evaluate_row, identity in rows:
        for suite in suites:
            video = video_for(ctx.dir / "videos" / f"{name}_{suite.name}.mp4", suite)
            res = evaluate_row(inp, ctx.store, suite, suite.domain_name(), name, video, video_optional=True)
            ctx.log(f"{name} on {suite.name} ({suite.domain_name()}): {res['summary']}")
            if res.get("video_error"):
                ctx.log(f"no video: {res['video_error']}")
            png = ctx.dir / "plots" / f"{name}_{suite.name}.png"
            plot_result(res, png, suite)
            res["identity"] = identity
            files = [(png, "plots")] + ([(res["video"], "video")] if res.get("video") else [])
            ctx.log_evaluation({k: v for k, v in res.items() if k != "identity"}, identity, suite=suite.name,
                               domain=suite.domain_name(), files=files)
            results.append(res)
    md = report_table(results)
    atomic_write_bytes(ctx.dir / "table.md", md.encode())
    atomic_write_bytes(ctx.dir / "table.csv", results_csv(results).encode())
    atomic_write_json(ctx.dir / "results.json", {"results": results})
    artifacts = ["table.md", "table.csv", "results.json", "plots"] + (["videos"] if (ctx.dir / "videos").is_dir()
                                                                        else [])
    return {"results": [{k: v for k, v in r.items() if k != per_episode_key} for r in results],
            "table": md, "artifacts": artifacts, "summary": "\n" + md}
