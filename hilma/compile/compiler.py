"""Experiment -> JobGraph: one job per stage, hashed over its own resolved sub-spec and its inputs' hashes."""

from __future__ import annotations

from typing import Any, Mapping

from hilma.compile import spaces
from hilma.compile.graph import EnvGraph, Job, JobGraph, LearnerGraph
from hilma.compile.symmetry import planner_action_mirror, planner_critic_mirror, planner_obs_mirror
from hilma.errors import HilmaUserError
from hilma.spec.experiment import STAGE_REFERENCES, TRAIN_DOMAIN, Experiment, referenced_suites
from hilma.spec.hashing import CODE_SCHEMA, CODE_VERSIONS, PROTOCOL_VERSIONS, graph_hash, job_hash
from hilma.spec.job import JobSpec
from hilma.spec.suite import Suite


# ---------------------------------------------------------------- smoke budgets


def smoke_experiment(exp: Experiment) -> Experiment:
    """The least budget that still runs every code path: a few iterations, a handful of envs."""
    stages = []
    for s in exp.stages:
        if s.kind == "stand":
            s = s.model_copy(update={"duration_s": min(s.duration_s, 0.5), "num_envs": min(s.num_envs, 2)})
        elif s.kind in ("train_controller", "train_baseline"):
            b = s.budget.model_copy(update={"num_envs": min(s.budget.num_envs, 8), "iterations": 2,
                                            "checkpoint_every": 1, "max_wall_s": None, "eval_episodes": 1})
            alg = s.algorithm.model_copy(update={"num_steps_per_env": 8, "num_mini_batches": 2})
            s = s.model_copy(update={"budget": b, "algorithm": alg})
        elif s.kind == "train_planner" and s.algorithm.kind == "ppo":  # on-policy: a few iterations, as a controller
            b = s.budget.model_copy(update={"num_envs": min(s.budget.num_envs, 4), "iterations": 2,
                                            "checkpoint_every": 1, "max_wall_s": None, "eval_episodes": 1})
            alg = s.algorithm.model_copy(update={"num_steps_per_env": 8, "num_mini_batches": 2})
            s = s.model_copy(update={"budget": b, "algorithm": alg})
        elif s.kind == "train_planner":
            steps = 48
            b = s.budget.model_copy(update={"num_envs": 1, "env_steps": steps, "checkpoint_every": 16,
                                            "max_wall_s": None, "eval_episodes": 1})
            upd: dict[str, Any] = {"warmup_steps": 16, "batch_size": 16, "utd_ratio": 2, "buffer_size": 1000}
            if s.algorithm.kind == "rlpd":
                upd["online_steps"] = steps
            s = s.model_copy(update={"budget": b, "algorithm": s.algorithm.model_copy(update=upd)})
        elif s.kind == "collect":
            s = s.model_copy(update={"transitions": min(s.transitions, 32)})
        elif s.kind == "motion_dataset":
            s = s.model_copy(update={"clips": min(s.clips, 4), "clip_s": min(s.clip_s, 0.5)})
        elif s.kind == "evaluate":
            s = s.model_copy(update={"episodes": 1})
        stages.append(s)
    return exp.model_copy(update={"stages": tuple(stages)})


# ---------------------------------------------------------------- per-job graphs


DEPTH_LATENT = 64  # the depth encoder's and its GRU's width (hilma.learn.depth_gru.DepthGRUModel's defaults)


def _depth_encoder(height: int, width: int) -> dict[str, Any]:
    """hilma.learn.depth_gru's encoder and GRU as `hilma compile` shows them, with their parameter count (for the
    capacity check): conv 5x5 x32, max-pool 2, conv 3x3 x64 (no padding), linear, GRU."""
    flat = 64 * ((height - 4) // 2 - 2) * ((width - 4) // 2 - 2)
    params = (25 * 32 + 32) + (9 * 32 * 64 + 64) + (flat * DEPTH_LATENT + DEPTH_LATENT) + 3 * (
        2 * DEPTH_LATENT * DEPTH_LATENT + 2 * DEPTH_LATENT)
    return {"layers": [], "params": params, "shows": f"1x{height}x{width} -> conv5x5x32 -> maxpool2 -> conv3x3x64 "
            f"-> {flat} -> {DEPTH_LATENT} -> gru{DEPTH_LATENT} (relu, relu)"}


def _mlp(inputs: int, hidden, outputs: int, activations) -> dict[str, Any]:
    acts = list(activations) if not isinstance(activations, str) else [activations] * len(hidden)
    return {"layers": [inputs, *hidden, outputs], "activations": acts}


def _physics(sim) -> dict[str, Any]:
    return {"timestep_s": sim.timestep_s, "substeps": sim.substeps, "policy_hz": round(1 / sim.policy_dt_s, 3),
            "solver": sim.solver, "cone": sim.cone, "impratio": sim.impratio, "foot_condim": sim.foot_condim}


def _space(layout: spaces.Layout) -> dict[str, Any]:
    return {"size": layout.size, "blocks": [[n, k] for n, k in layout.blocks]}


def _randomization_wrappers(rand) -> tuple[str, ...]:
    dyn = rand.dynamics
    if not dyn.enabled:
        return ()
    if dyn.latency_s.high > 0:
        return ("dynamics_randomization", f"latency({dyn.latency_s.low * 1e3:g}-{dyn.latency_s.high * 1e3:g} ms)")
    return ("dynamics_randomization",)


def _controller_graphs(exp: Experiment, stage) -> tuple[EnvGraph, LearnerGraph]:
    actor = spaces.controller_actor_layout(exp.robot, stage.observation)
    obs = {"actor": _space(actor)}
    critic_in = actor.size
    if stage.observation.privileged_critic:
        priv = spaces.controller_privileged_layout(exp.robot)
        obs["privileged"] = _space(priv)
        critic_in += priv.size
    action = spaces.controller_action_layout(exp.robot)
    wrappers = ["cpg_bezier_goal", f"history({stage.observation.history_steps})", "obs_noise",
                *_randomization_wrappers(stage.randomization)]
    env = EnvGraph(
        world=(f"robot:{exp.robot.name}", "floor"),
        wrappers=tuple(wrappers),
        observation=obs,
        action={**_space(action), "scale_rad": exp.robot.action_scale_rad},
        physics=_physics(exp.sim),
    )
    alg = stage.algorithm
    learner = LearnerGraph(
        algorithm=alg.kind,
        networks={
            "actor": _mlp(actor.size, alg.actor_hidden, action.size, alg.activation),
            "critic": _mlp(critic_in, alg.critic_hidden, 1, alg.activation),
        },
        hyperparameters=alg.model_dump(mode="json", exclude={"kind", "actor_hidden", "critic_hidden"}),
    )
    return env, learner


def _check_mirror(exp: Experiment, stage) -> None:
    """Mirror augmentation (DroQ's) and symmetry (PPO's) need a task and ranges with a mirror: say so before any
    job runs."""
    if getattr(stage.algorithm, "mirror_augmentation", False):
        field = "mirror_augmentation"
    elif getattr(stage.algorithm, "symmetry", None) is not None:
        field = "symmetry"
    else:
        return
    try:
        planner_obs_mirror(stage.task, stage.observation)
        if field == "symmetry" and stage.observation.privileged_critic:
            planner_critic_mirror(stage.task, stage.observation)
        planner_action_mirror(exp.residual, exp.gait)
    except HilmaUserError as exc:
        raise HilmaUserError(f"stages.{stage.name}.algorithm.{field}: {exc}") from None


def _planner_graphs(exp: Experiment, stage, suites: Mapping[str, Suite]) -> tuple[EnvGraph, LearnerGraph]:
    _check_mirror(exp, stage)
    task = stage.task
    obs_layout = spaces.planner_obs_layout(task, stage.observation)
    obs = {"actor": _space(obs_layout)}
    d = stage.observation.depth
    if d is not None:
        obs["depth"] = {"size": d.width * d.height, "shape": [1, d.height, d.width], "blocks": [["depth", 1]]}
    action = spaces.planner_action_layout()
    domain = suites[stage.domain].sim if stage.domain != TRAIN_DOMAIN else exp.sim
    env = EnvGraph(
        world=(f"robot:{exp.robot.name}", "floor", task.world()),
        wrappers=("frozen_controller", f"planner_every:{stage.planner_interval}", "action_clip(residual ranges)")
        + ((f"domain:{stage.domain}",) if stage.domain != TRAIN_DOMAIN else _randomization_wrappers(stage.randomization)),
        observation=obs,
        action=_space(action),
        physics=_physics(domain),
    )
    alg = stage.algorithm
    if alg.kind == "ppo":
        critic = spaces.planner_critic_layout(task, stage.observation)
        if critic.size:
            obs["privileged"] = _space(critic)
        nets = {"actor": _mlp(obs_layout.size, alg.actor_hidden, action.size, alg.activation),
                "critic": _mlp(obs_layout.size + critic.size, alg.critic_hidden, 1, alg.activation)}
        if d is not None:  # the recurrent depth model (hilma.learn.depth_gru): CNN + GRU beside the state
            nets = {"depth_encoder": _depth_encoder(d.height, d.width),
                    "actor": _mlp(obs_layout.size + DEPTH_LATENT, alg.actor_hidden, action.size, alg.activation),
                    "critic": nets["critic"]}
    else:
        nets = {"actor": _mlp(obs_layout.size, alg.actor_hidden, 2 * action.size, alg.actor_activations)}
        for q in range(alg.num_qs):
            nets[f"q{q}"] = _mlp(obs_layout.size + action.size, alg.critic_hidden, 1, "relu")
            nets[f"q{q}"]["norm"] = "dropout+layernorm" if alg.critic_layer_norm else "dropout"
    learner = LearnerGraph(algorithm=alg.kind, networks=nets,
                           hyperparameters=alg.model_dump(mode="json", exclude={"kind"}))
    return env, learner


def _baseline_graphs(exp: Experiment, stage) -> tuple[EnvGraph, LearnerGraph]:
    """An end-to-end baseline (hilma.envs.baseline_navload): joint targets at the policy rate, NavLoad's world."""
    alg, task = stage.algorithm, stage.task
    actor = spaces.baseline_obs_layout(task, exp.robot, stage.observation, alg.kind == "motion_tracking")
    obs = {"actor": _space(actor)}
    critic_in = actor.size
    if stage.observation.privileged_critic:
        priv = spaces.baseline_privileged_layout(exp.robot)
        obs["privileged"] = _space(priv)
        critic_in += priv.size
    action = spaces.controller_action_layout(exp.robot)
    command = ("nominal_cpg_reference(fixed_command)" if getattr(alg, "command_source", "") == "fixed_trot"
               else "heuristic_command(toward_load)")
    if alg.kind == "motion_tracking":
        command = command.replace("heuristic_command", "nominal_cpg_reference")
    wrappers = ["joint_targets(default pose + action_scale)", f"history({stage.observation.history_steps})",
                "obs_noise", "navload_episodes", command, *_randomization_wrappers(stage.randomization)]
    nets = {"actor": _mlp(actor.size, alg.actor_hidden, action.size, alg.activation),
            "critic": _mlp(critic_in, alg.critic_hidden, 1, alg.activation)}
    if alg.kind == "amp":
        amp = spaces.amp_state_layout(exp.robot)
        obs["amp_state"] = _space(amp)
        wrappers.append("amp_style_reward(discriminator)")
        nets["discriminator"] = _mlp(2 * amp.size, alg.discriminator_hidden, 1, "relu")
    env = EnvGraph(world=(f"robot:{exp.robot.name}", "floor", task.world()), wrappers=tuple(wrappers),
                   observation=obs, action={**_space(action), "scale_rad": exp.robot.action_scale_rad},
                   physics=_physics(exp.sim))
    learner = LearnerGraph(algorithm=alg.kind, networks=nets,
                           hyperparameters=alg.model_dump(mode="json", exclude={"kind", "actor_hidden", "critic_hidden"}))
    return env, learner


def _stand_graph(exp: Experiment) -> EnvGraph:
    return EnvGraph(world=(f"robot:{exp.robot.name}", "floor"), wrappers=("joint_pd(default pose)",),
                    observation={}, action={"size": 0, "blocks": []}, physics=_physics(exp.sim))


# ---------------------------------------------------------------- compile


def _needs(stage) -> tuple[str, ...]:
    out: list[str] = []
    for field in STAGE_REFERENCES.get(stage.kind, {}):
        value = getattr(stage, field)
        for ref in (value,) if isinstance(value, str) else (value or ()):
            if ref not in out:
                out.append(ref)
    return tuple(out)


def inherited_seed(stage, seed: int):
    """A stage seed equal to the one it would inherit (the experiment's) is the same computation as no seed:
    the job spec leaves it unset, so both hash alike and share one cache entry (a sweep's point seed=0 is the
    unswept run). Stages that set no seed, or another one, are unchanged, as are their hashes."""
    return stage.model_copy(update={"seed": None}) if stage.seed is not None and stage.seed == seed else stage


def compile_experiment(exp: Experiment, suites: Mapping[str, Suite], smoke: bool = False) -> JobGraph:
    """Compile a validated experiment. `suites` maps every referenced suite name to its spec."""
    missing = [n for n in referenced_suites(exp) if n not in suites]
    if missing:
        raise HilmaUserError(f"suites not found: {', '.join(missing)}")
    if smoke:
        exp = smoke_experiment(exp)
        suites = {n: s.smoke() for n, s in suites.items()}
    jobs: list[Job] = []
    hashes: dict[str, str] = {}
    for stage in exp.stages:
        needs = _needs(stage)
        used_suites = sorted(n for n in referenced_suites(exp.model_copy(update={"stages": (stage,)})))
        protocols = {suites[n].kind for n in used_suites} if stage.kind == "evaluate" else set()
        versions = {k: v for k, v in sorted(PROTOCOL_VERSIONS.items()) if k in protocols and v > 1}
        if stage.kind == "evaluate" and stage.nominal_gait_row and protocols != {"stepostone"}:
            raise HilmaUserError(f"stage {stage.name}: nominal_gait_row is a row of StepOStone evaluations, and its "
                                 f"domains name {', '.join(sorted(protocols - {'stepostone'})) or 'no'} suites")
        spec = JobSpec(schema_version=CODE_SCHEMA, kind=stage.kind, code_version=CODE_VERSIONS[stage.kind],
                       protocol_versions=versions,
                       stage=inherited_seed(stage, exp.seed), robot=exp.robot, sim=exp.sim, gait=exp.gait,
                       residual=exp.residual,
                       seed=exp.seed if stage.seed is None else stage.seed,
                       suites={n: suites[n] for n in used_suites}, inputs={n: hashes[n] for n in needs},
                       smoke=smoke)
        env = learner = None
        if stage.kind == "stand":
            env = _stand_graph(exp)
        elif stage.kind == "train_controller":
            env, learner = _controller_graphs(exp, stage)
        elif stage.kind == "train_planner":
            env, learner = _planner_graphs(exp, stage, suites)
        elif stage.kind == "train_baseline":
            env, learner = _baseline_graphs(exp, stage)
        h = job_hash(spec)
        hashes[stage.name] = h
        jobs.append(Job(stage.name, stage.kind, needs, spec, h, env, learner))
    resolved = exp.model_dump(mode="json")
    resolved["suites"] = {n: s.model_dump(mode="json") for n, s in suites.items()}
    return JobGraph(experiment=exp.name, hash=graph_hash(hashes, smoke), smoke=smoke,
                    jobs=tuple(jobs), resolved=resolved)
