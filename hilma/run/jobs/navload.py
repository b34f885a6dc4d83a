"""NavLoad jobs: train a planner (DroQ, or RLPD on prior data), collect target-domain data, evaluate (Table I)."""

from __future__ import annotations

import time
from pathlib import Path
from functools import partial
from typing import Any

import numpy as np
import torch

from hilma.compile.symmetry import planner_action_mirror, planner_obs_mirror
from hilma.envs.navload import NavLoadDomain, make_navload_env
from hilma.envs.subproc import SubprocEnv
from hilma.errors import HilmaUserError
from hilma.eval.baseline import evaluate_navload_policy
from hilma.eval.navload import plot_paths, precision_table, radius_key, results_table
from hilma.eval.policy_ref import controller_of, load_controller, policy_identity
from hilma.eval.table1 import table1_markdown
from hilma.eval.video.clip import VideoRequest
from hilma.learn.augment import mirrored_sampler
from hilma.learn.droq import DroQ
from hilma.learn.planner_policy import PLANNER_FILE, load_planner, save_planner
from hilma.learn.replay import ReplayBuffer
from hilma.learn.rlpd import mixed_sampler
from hilma.run.context import JobContext
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.spec.suite import NavLoadSuite
from hilma.store import read_job_spec
from hilma.tracking import SAMPLES_KEY, TRAIN_SUCCESS_CURVE
from hilma.storage import (NO_ENV_STATE, array_state, atomic_torch_save, atomic_write_bytes, atomic_write_json,
                           load_checkpoint, load_latest_checkpoint, rng_state, set_rng_state, state_array,
                           state_dict_mismatch)

PRIOR_FILE = "prior_data.pt"
COLLECT_CHECKPOINT_EVERY = 1000  # transitions between a collection's checkpoints


def load_prior_data(path: Path, collect_stage: str) -> dict:
    """The replay buffer a collect job wrote, or one line naming the file and the stage that rewrites it."""
    redo = f"run the experiment again with --rerun {collect_stage}"
    try:
        state = load_checkpoint(path)
    except HilmaUserError:
        raise HilmaUserError(f"{path}: the prior data of collect stage {collect_stage!r} is not readable (a "
                             f"damaged file?); {redo}") from None
    problem = ReplayBuffer.state_problem(state)
    if problem:
        raise HilmaUserError(f"{path}: the prior data of collect stage {collect_stage!r} is not a replay buffer "
                             f"({problem}); {redo}")
    return state


# ---------------------------------------------------------------- train_planner


def run_planner_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    controller = ctx.inputs[stage.controller]
    env_args = dict(spec=ctx.spec, controller=load_controller(controller.path),
                    domain=NavLoadDomain.named(stage.domain, ctx.spec, stage.task), task=stage.task,
                    observation=stage.observation, num_envs=stage.budget.num_envs,
                    # dynamics randomization belongs to the training sim; a target domain is what it is
                    randomization=stage.randomization if stage.domain == TRAIN_DOMAIN else None)
    # With two cores the env steps in a child process while the learner updates: the same numbers, sooner.
    pipelined = ctx.num_cpus >= 2
    env = SubprocEnv(make_navload_env, **env_args, sim_threads=1) if pipelined else make_navload_env(**env_args)
    try:
        return _train_planner(ctx, env, controller)
    finally:
        env.close()


def _train_planner(ctx: JobContext, env, controller) -> dict[str, Any]:
    stage = ctx.stage
    alg = stage.algorithm
    agent = DroQ(env.obs_dim, env.act_dim, alg, seed=ctx.seed)
    if stage.init_actor is not None:  # a checkpoint loaded below replaces it with the actor trained since
        _init_actor(ctx, agent, stage.init_actor, env.obs_dim, env.act_dim)
    rlpd = alg.kind == "rlpd"
    total = alg.online_steps if rlpd else (stage.budget.env_steps or 1)
    online = ReplayBuffer(min(alg.buffer_size, total * env.num_envs + 1), env.obs_dim, env.act_dim)
    gen = torch.Generator().manual_seed(ctx.seed + 11)
    if rlpd:
        prior_state = load_prior_data(ctx.inputs[stage.prior_data].path / PRIOR_FILE, stage.prior_data)
        prior_obs_dim = int(prior_state["obs"].shape[1])
        if prior_obs_dim != env.obs_dim:
            raise HilmaUserError(f"job {stage.name!r}: its prior data ({stage.prior_data}) has {prior_obs_dim}-dim "
                                 f"observations, this planner observes {env.obs_dim}: give both planner stages "
                                 "the same task observation settings (e.g. robot_frame_obs)")
        prior = ReplayBuffer(int(prior_state["capacity"]), env.obs_dim, env.act_dim)
        prior.load_state_dict(prior_state)
        sample = mixed_sampler(prior, online, alg.offline_ratio, gen)
        ctx.log(f"RLPD: {len(prior):,} prior transitions, {100 * alg.offline_ratio:.0f}% of each batch")
    else:
        sample = partial(online.sample, generator=gen)
    if alg.mirror_augmentation:
        sample = mirrored_sampler(sample, planner_obs_mirror(stage.task, stage.observation),
                                  planner_action_mirror(ctx.spec.residual, ctx.spec.gait), gen)
        ctx.log("mirror augmentation: half of each batch is mirrored left-right")
    ckpt_path = ctx.checkpoint_dir / "planner.pt"
    step, stats = 0, {"episodes": 0, "successes": 0, "returns": [], "wall_s": 0.0}
    prior_done = False
    ck = load_latest_checkpoint(ckpt_path, ctx.log)
    if ck is not None:
        agent.load_state_dict(ck["agent"])
        online.load_state_dict(ck["online"])
        step = int(ck["step"])
        prior_done = bool(ck.get("prior_updates_done", False))
        if "sample_rng" in ck:
            gen.set_state(ck["sample_rng"])
        stats.update(episodes=int(ck["episodes"]), successes=int(ck["successes"]), wall_s=float(ck["wall_s"]))
        ctx.log(f"resuming from checkpoint at step {step} ({len(online):,} transitions kept)")
    ctx.resumed_at(step if ck is not None else None)
    # The rollout between steps (the env's state, its observation, the returns so far, the warm-up rng): in
    # every checkpoint of the loop, so that a resumed job goes on exactly as the job run straight through.
    loop: dict[str, Any] = {}

    def save_checkpoint() -> None:  # everything a resumed job needs, prior updates counted as done
        state = {"agent": agent.state_dict(), "online": online.state_dict(), "step": step,
                 "episodes": stats["episodes"], "successes": stats["successes"], "wall_s": stats["wall_s"],
                 "prior_updates_done": True, "sample_rng": gen.get_state()}
        if loop:
            state["loop"] = {"env": env.get_state(), "obs": array_state(loop["obs"]),
                             "ep_return": array_state(loop["ep_return"]), "rng": rng_state(loop["rng"]),
                             "returns": torch.tensor(stats["returns"], dtype=torch.float64),
                             "losses": dict(loop["losses"])}
        ctx.flush_metrics()  # what the checkpoint holds is logged before it exists
        atomic_torch_save(state, ckpt_path)

    if rlpd and alg.prior_updates and not prior_done:
        # The online buffer is still empty, so `sample` draws prior rows only (mirrored too, if asked).
        _pretrain_on_prior(ctx, agent, sample, alg.prior_updates)
        save_checkpoint()
    saved_loop = ck.get("loop") if ck is not None else None
    if saved_loop is not None and _restore_env(ctx, env, saved_loop["env"], ckpt_path):
        obs = state_array(saved_loop["obs"])
        ep_return = state_array(saved_loop["ep_return"])
        rng = np.random.default_rng()
        set_rng_state(rng, saved_loop["rng"])
        stats["returns"] = saved_loop["returns"].tolist()
        losses: dict[str, float] = {k: float(v) for k, v in saved_loop["losses"].items()}
    else:
        if step > 0 and saved_loop is None:  # (a checkpoint at step 0 is that of the prior updates: no rollout yet)
            ctx.log(f"{ckpt_path.name}: {NO_ENV_STATE} (written before checkpoints kept it); the env starts afresh")
        obs = env.reset()
        ep_return = np.zeros(env.num_envs)
        rng = np.random.default_rng(ctx.seed + step)
        losses = {}
    t0, last_log = time.time(), time.time()
    logged = (stats["episodes"], stats["successes"])  # at the last metrics (= the checkpoint resumed from)
    bar = ctx.progress(total, "planner steps", start=step, what="training")
    while step < total:
        if step < alg.warmup_steps:
            action = rng.uniform(-1, 1, size=(env.num_envs, env.act_dim)).astype(np.float32)
        else:
            action = agent.act(obs).numpy()
        # The update sees the transitions collected so far, not the one of this step (that one is still in
        # flight in a SubprocEnv): pipelined and in-process runs are the same computation.
        env.step_async(action)
        if step >= alg.warmup_steps and len(online) >= 1:
            losses = agent.update(sample)
        next_obs, reward, terminated, truncated, info = env.step_wait()
        online.add(obs, action, reward, info["final_obs"], terminated.astype(np.float32))
        ep_return += reward
        for i in np.nonzero(terminated | truncated)[0]:
            stats["episodes"] += 1
            stats["successes"] += int(info["success"][i] and not info["fell"][i])
            stats["returns"].append(float(ep_return[i]))
            ep_return[i] = 0.0
        obs = next_obs
        step += 1
        loop.update(obs=obs, ep_return=ep_return, rng=rng, losses=losses)
        bar.update(1, f"{stats['episodes']} episodes, {stats['successes']} successes")
        if step % stage.budget.checkpoint_every == 0 or step == total:
            stats["wall_s"] += time.time() - t0
            t0 = time.time()
            recent = stats["returns"][-20:]
            metrics = {"planner/episode_return": float(np.mean(recent)) if recent else 0.0,
                       "planner/episodes": stats["episodes"],
                       "planner/success_rate": stats["successes"] / max(stats["episodes"], 1),
                       **{f"planner/{k}": v for k, v in losses.items()}}
            ended = stats["episodes"] - logged[0]
            if ended:  # the episodes that ended since the last point, as the baselines' PPO curve counts them
                metrics.update({TRAIN_SUCCESS_CURVE: (stats["successes"] - logged[1]) / ended,
                                SAMPLES_KEY: step * env.num_envs})
            logged = (stats["episodes"], stats["successes"])
            ctx.metrics(metrics, step)
            save_checkpoint()
        if time.time() - last_log > 30 or step == total:
            last_log = time.time()
            rate = step / max(stats["wall_s"] + time.time() - t0, 1e-9)
            ctx.log(f"step {step}/{total}  episodes {stats['episodes']}  successes {stats['successes']}  "
                    f"return(last 20) {np.mean(stats['returns'][-20:]) if stats['returns'] else 0:.2f}  "
                    f"{rate:.1f} steps/s  ETA {(total - step) / max(rate, 1e-9) / 60:.1f} min")
    bar.close()
    save_planner(ctx.dir / PLANNER_FILE, agent.actor, env.obs_dim, env.act_dim)
    samples = step * env.num_envs
    return {"samples": samples, "planner_steps": step, "train_wall_s": round(stats["wall_s"], 1),
            "episodes": stats["episodes"], "train_success_rate": stats["successes"] / max(stats["episodes"], 1),
            "controller_hash": controller.hash, "domain": stage.domain, "artifacts": ["policy"],
            "policy": PLANNER_FILE,
            "summary": f"{step} planner steps in {stage.domain}, {stats['episodes']} episodes, "
                       f"{stats['successes']} successes, {stats['wall_s'] / 60:.1f} min"}


def _restore_env(ctx: JobContext, env, state: dict, ckpt_path: Path) -> bool:
    """Put a checkpoint's env state into `env` (in process or a SubprocEnv); False, said in one line, if it does
    not fit (the env then starts afresh)."""
    try:
        env.set_state(state)
    except (ValueError, KeyError) as exc:
        ctx.log(f"{ckpt_path.name}: {NO_ENV_STATE} (it does not fit this env: {exc}); the env starts afresh")
        return False
    return True


def _init_actor(ctx: JobContext, agent: DroQ, stage_name: str, obs_dim: int, act_dim: int) -> None:
    """Start the agent's actor from the final actor of planner stage `stage_name` (PlannerStage.init_actor)."""
    path = ctx.inputs[stage_name].path / PLANNER_FILE
    state = load_checkpoint(path)
    if (int(state["obs_dim"]), int(state["act_dim"])) != (obs_dim, act_dim):
        raise HilmaUserError(f"stages.{ctx.stage.name}.init_actor: {stage_name}'s actor maps {int(state['obs_dim'])} "
                             f"observations to {int(state['act_dim'])} actions, this planner {obs_dim} to {act_dim}")
    try:
        agent.actor.load_state_dict(state["actor_state_dict"])
    except RuntimeError as exc:  # another actor_hidden / activations
        raise HilmaUserError(f"stages.{ctx.stage.name}.init_actor: {stage_name}'s actor has another architecture "
                             f"than this planner's algorithm.actor_hidden ({state_dict_mismatch(exc)})") from None
    ctx.log(f"actor initialised from {stage_name}'s ({path})")


def _pretrain_on_prior(ctx: JobContext, agent: DroQ, sample, updates: int) -> None:
    """RLPD's optional updates on the prior data alone (RLPDSpec.prior_updates), before any online step."""
    t0, last_log = time.time(), time.time()
    bar = ctx.progress(updates, "updates", what="prior-data updates")
    for k in range(1, updates + 1):
        losses = agent.update(sample)
        bar.update(1)
        if time.time() - last_log > 30 or k == updates:
            last_log = time.time()
            rate = k / max(time.time() - t0, 1e-9)
            ctx.log(f"prior updates {k}/{updates}  q {losses['q']:.2f}  critic loss {losses['critic_loss']:.4f}  "
                    f"{rate:.1f} updates/s  ETA {(updates - k) / rate / 60:.1f} min")
    bar.close()
    ctx.metrics({f"planner/prior_{k}": v for k, v in losses.items()}, 0)


# ---------------------------------------------------------------- collect


def with_exploration(actions: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """A planner's deterministic actions plus N(0, std) noise, clipped to [-1, 1]: RLPD's prior data then covers
    a little around the policy's behaviour (std 0: the actions as they are, nothing drawn)."""
    if std > 0:
        actions = np.clip(actions + rng.normal(0, std, size=actions.shape), -1, 1)
    return actions.astype(np.float32)


def run_collect_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    planner = ctx.inputs[stage.policy]
    pspec = read_job_spec(planner.path)
    act = load_planner(planner.path, pspec)
    task = pspec.stage.task
    if stage.end_on_success:
        task = task.model_copy(update={"end_on_success": True})
    env = make_navload_env(ctx.spec, load_controller(controller_of(planner, ctx.store)),
                           NavLoadDomain.named(stage.domain, ctx.spec, task), task, pspec.stage.observation,
                           num_envs=stage.num_envs)
    buffer = ReplayBuffer(stage.transitions, env.obs_dim, env.act_dim)
    ckpt = ctx.checkpoint_dir / "collect.pt"
    episodes, successes, falls = 0, 0, 0
    state = load_latest_checkpoint(ckpt, ctx.log)
    if state is not None:
        if "buffer" not in state:  # a checkpoint of the transitions alone: no counts
            state = {"buffer": state, "counts": (0, 0, 0)}
        buffer.load_state_dict(state["buffer"])
        # The episodes counted before the kill; those in flight then go on with the env state (from a checkpoint
        # written before it was kept they start over, uncounted).
        episodes, successes, falls = (int(x) for x in state["counts"])
        ctx.log(f"resuming collection at {len(buffer):,} transitions")
    saved_loop = state.get("loop") if state is not None else None
    if saved_loop is not None and _restore_env(ctx, env, saved_loop["env"], ckpt):
        obs = state_array(saved_loop["obs"])
        rng = np.random.default_rng()
        set_rng_state(rng, saved_loop["rng"])
    else:
        if state is not None and saved_loop is None:
            ctx.log(f"{ckpt.name}: {NO_ENV_STATE} (written before checkpoints kept it); the env starts afresh")
        rng = np.random.default_rng(ctx.seed + len(buffer))
        obs = env.reset()
    t0 = time.time()
    bar = ctx.progress(stage.transitions, "transitions", start=len(buffer), what=f"collecting in {stage.domain}")
    while len(buffer) < stage.transitions:
        action = with_exploration(act(obs), stage.exploration_std, rng)
        next_obs, reward, terminated, truncated, info = env.step(action)
        room = stage.transitions - len(buffer)
        buffer.add(obs[:room], action[:room], reward[:room], info["final_obs"][:room],
                   terminated[:room].astype(np.float32))
        done = terminated | truncated
        episodes += int(done.sum())
        successes += int((info["success"] & done & ~info["fell"]).sum())
        falls += int(info["fell"].sum())
        obs = next_obs
        bar.set(len(buffer), f"{episodes} episodes, {successes} in the goal, {falls} falls")
        if len(buffer) % COLLECT_CHECKPOINT_EVERY < env.num_envs or len(buffer) >= stage.transitions:
            # the env's state, its observation and the exploration rng: a resumed collection goes on exactly
            atomic_torch_save({"buffer": buffer.state_dict(), "counts": torch.tensor([episodes, successes, falls]),
                               "loop": {"env": env.get_state(), "obs": array_state(obs), "rng": rng_state(rng)}},
                              ckpt)
            ctx.log(f"{len(buffer):,}/{stage.transitions:,} transitions in {stage.domain}")
    bar.close()
    atomic_torch_save(buffer.state_dict(), ctx.dir / PRIOR_FILE)
    env.close()
    return {"transitions": len(buffer), "samples": len(buffer), "domain": stage.domain, "num_envs": env.num_envs,
            "episodes": episodes,
            "episode_successes": successes, "episode_falls": falls, "collect_wall_s": round(time.time() - t0, 1),
            "summary": f"{len(buffer):,} transitions from {stage.policy} in {stage.domain}: {episodes} episodes, "
                       f"{successes} ending in the goal, {falls} falls"}


# ---------------------------------------------------------------- evaluate


def _protocol_suite(ctx: JobContext, domain: str) -> tuple[NavLoadSuite, str]:
    """(suite, the name of the suite whose protocol it is): a suite domain uses its own protocol; the training sim
    uses the stage's train_protocol suite's, else the first navload suite's (or the default one's)."""
    if domain != TRAIN_DOMAIN:
        return ctx.spec.suite(domain), domain
    if ctx.stage.train_protocol:
        suite = ctx.spec.suite(ctx.stage.train_protocol)
        if suite.kind != "navload":
            raise HilmaUserError(f"stages.{ctx.stage.name}.train_protocol: {suite.name} is a {suite.kind} suite, not "
                                 "a NavLoad one")
        return suite.model_copy(update={"name": TRAIN_DOMAIN}), suite.name
    for suite in ctx.spec.suites.values():
        if suite.kind == "navload":
            return suite.model_copy(update={"name": TRAIN_DOMAIN}), suite.name
    return NavLoadSuite(name=TRAIN_DOMAIN), "default"


def _video_request(which: str, path: Path) -> VideoRequest | None:
    """The evaluate stage's `video` (none | first | all) as the evaluation's video request."""
    return None if which == "none" else VideoRequest(path, attempt=1 if which == "first" else None)


def run_evaluate_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    results = []
    for name in stage.policies:
        inp = ctx.inputs[name]
        spec = read_job_spec(inp.path, name)
        identity = policy_identity(name, inp.hash, spec)
        trained_in = getattr(spec.stage, "domain", TRAIN_DOMAIN)  # RLPD's target domain; baselines: the training sim
        for domain in stage.domains_of(name):
            suite, protocol = _protocol_suite(ctx, domain)
            video = _video_request(stage.video, ctx.dir / "videos" / f"{name}_{domain}.mp4")
            res = evaluate_navload_policy(inp, ctx.store, suite, domain, name, video)  # a planner or a baseline
            avg = "n/a (no success)" if res["avg_time_s"] is None else f"{res['avg_time_s']:.1f} s"
            ctx.log(f"{name} on {domain}: {100 * res['success_rate']:.1f}% entered the goal disc, "
                    f"{100 * res[radius_key(max(suite.precision_radii_m))]:.1f}% at rest within "
                    f"{max(suite.precision_radii_m):g} m, avg time {avg}")
            png = ctx.dir / "plots" / f"{name}_{domain}.png"
            plot_paths(res, png, suite.success_radius_m)
            res.update(identity=identity, suite=protocol, trained_in=trained_in)
            # one child run of this job's run per (policy, suite): hilma eval's scheme (hilma.tracking)
            files = [(png, "plots")] + ([(Path(res["video"]), "video")] if res.get("video") else [])
            ctx.log_evaluation({k: v for k, v in res.items() if k != "identity"}, identity, suite=protocol,
                               domain=domain, files=files)
            results.append(res)
    md, csv = results_table(results)
    if stage.layout == "table1":
        md = table1_markdown(results)
    md += "\n" + precision_table(results)
    atomic_write_bytes(ctx.dir / "table.md", md.encode())
    atomic_write_bytes(ctx.dir / "table.csv", csv.encode())
    atomic_write_json(ctx.dir / "results.json", {"results": results})
    artifacts = ["table.md", "table.csv", "results.json", "plots"] + (["videos"] if stage.video != "none" else [])
    return {"results": [{k: v for k, v in r.items() if k != "episodes"} for r in results],
            "table": md, "artifacts": artifacts, "summary": "\n" + md}
