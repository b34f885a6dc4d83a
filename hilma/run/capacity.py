"""Before any job starts: does each job fit where it runs (CPUs, GPUs, memory)? One line for each that does not.

A sibling of hilma.run.executors.check_buildable: a job that cannot fit would otherwise be scheduled and wait
forever (Ray holds a task that asks for more CPUs than exist) or be killed for memory hours into a run.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable, Mapping


from hilma.compile.graph import Job
from hilma.errors import HilmaUserError
from hilma.spec.load import dotted
from hilma.spec.runner import RunnerSpec

# Measured: ControllerEnv grows by ~180 KB per env (its per-env MjModel copy, state rows and observation
# buffers; 1,024 envs against 8 on the dev machine). Rounded up; a NavLoad env is of the same order.
ENV_BYTES = 256 * 1024
FLOAT_BYTES = 4
OPTIMIZER_COPIES = 4  # a network's weights, gradients and Adam's two moments
BUFFER_COPIES = 2  # a replay buffer's state_dict clones its filled rows at each checkpoint
COLLECT_ENVS = 8  # hilma.run.jobs.navload.run_collect_job

Where = Callable[[tuple], str]  # a field path -> "FILE:LINE" (or any prefix that names the file)


@dataclass(frozen=True)
class Machine:
    """What jobs can use: CPUs and GPUs (None = unknown), the memory of the largest node (None = unknown)."""

    cpus: float
    memory_bytes: int | None
    gpus: float | None = None
    cpus_from: str = "this machine"


@dataclass(frozen=True)
class Need:
    path: tuple  # the field that sets this much, from the experiment's root: ("stages", NAME, ...)
    what: str
    bytes: int


def machine_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the CPUs this process may use (a container's, a taskset's)
    except AttributeError:
        return os.cpu_count() or 1


def local_machine(runner: RunnerSpec) -> Machine:
    """The embedded Ray's CPUs (the runner's num_cpus, else this machine's) and this machine's memory."""
    import psutil

    cpus_from = f"runner {runner.name} (num_cpus)" if runner.num_cpus else "this machine"
    return Machine(float(runner.num_cpus or machine_cpus()), int(psutil.virtual_memory().total), None, cpus_from)


def ray_machine(ray, with_memory: bool) -> Machine:
    """What a started Ray has: its CPUs and GPUs, and (with_memory: a cluster, whose nodes are not this
    machine) the memory its largest node offers tasks."""
    res = ray.cluster_resources()
    memory = None
    if with_memory:
        memory = int(max((n.get("Resources", {}).get("memory", 0) for n in ray.nodes() if n.get("Alive")),
                         default=0)) or None
    what = "the Ray cluster" if with_memory else "the embedded Ray"
    return Machine(float(res.get("CPU", 0.0)), memory, float(res.get("GPU", 0.0)), what)


# ---------------------------------------------------------------- memory a job needs


def _space(job: Job | None, group: str = "actor") -> tuple[int, int]:
    """(observation size, action size) of a job's env graph; (0, 0) without one."""
    if job is None or job.env is None:
        return 0, 0
    return int(job.env.observation.get(group, {}).get("size", 0)), int(job.env.action.get("size", 0))


def _network_bytes(job: Job) -> int:
    if job.learner is None:
        return 0
    params = 0
    for net in job.learner.networks.values():
        layers = net["layers"]
        params += net.get("params") or sum(a * b + b for a, b in zip(layers, layers[1:]))
    return params * FLOAT_BYTES * OPTIMIZER_COPIES


def _row_bytes(obs: int, act: int) -> int:
    return (2 * obs + act + 2) * FLOAT_BYTES  # obs, next_obs, action, reward, terminated


def _input(job: Job, stage: str, jobs: Mapping[str, Job]) -> Job | None:
    """The job `job` reads as its input `stage` (in a sweep, that stage's job for this job's point)."""
    for name in job.needs:
        if name.split("[", 1)[0] == stage:
            return jobs.get(name)
    return jobs.get(stage)


def memory_needs(job: Job, jobs: Mapping[str, Job]) -> list[Need]:
    """The big allocations of a job, each with the field that sets it."""
    stage = job.spec.stage
    at = ("stages", job.stage_name)
    needs: list[Need] = []
    if job.kind == "stand":
        needs.append(Need(at + ("num_envs",), f"{stage.num_envs:,} envs", stage.num_envs * ENV_BYTES))
    elif job.kind in ("train_controller", "train_baseline", "train_planner"):
        n = stage.budget.num_envs
        needs.append(Need(at + ("budget", "num_envs"), f"{n:,} envs", n * ENV_BYTES))
        needs.append(Need(at + ("algorithm",), "networks and optimizer", _network_bytes(job)))
    alg = getattr(stage, "algorithm", None)
    if job.kind in ("train_controller", "train_baseline"):
        obs = sum(int(g.get("size", 0)) for g in job.env.observation.values()) if job.env else 0
        act = _space(job)[1]
        steps = alg.num_steps_per_env
        # rsl-rl's rollout storage: observations, actions, mean and std, log-probs, values, returns, rewards
        rollout = steps * stage.budget.num_envs * (obs + 3 * act + 5) * FLOAT_BYTES
        needs.append(Need(at + ("algorithm", "num_steps_per_env"), f"rollout of {steps:,} steps", rollout))
    if job.kind == "train_baseline" and alg.kind == "amp":
        samples = alg.num_steps_per_env * stage.budget.num_envs * (stage.budget.iterations or 1)
        rows = min(alg.replay_size, samples)  # hilma.run.jobs.baseline.baseline_train_config
        state = int(job.env.observation.get("amp_state", {}).get("size", 0)) if job.env else 0
        needs.append(Need(at + ("algorithm", "replay_size"), f"AMP replay of {rows:,} transitions",
                          rows * 2 * state * FLOAT_BYTES))
    if job.kind == "train_planner" and alg.kind != "ppo":
        obs, act = _space(job)
        total = alg.online_steps if alg.kind == "rlpd" else (stage.budget.env_steps or 1)
        steps = total * stage.budget.num_envs + 1
        rows = min(alg.buffer_size, steps)  # hilma.run.jobs.navload._train_planner
        field = ("algorithm", "buffer_size") if alg.buffer_size <= steps else (
            ("algorithm", "online_steps") if alg.kind == "rlpd" else ("budget", "env_steps"))
        needs.append(Need(at + field, f"replay buffer of {rows:,} transitions",
                          rows * _row_bytes(obs, act) * BUFFER_COPIES))
        collect = _input(job, stage.prior_data, jobs) if stage.prior_data else None
        if collect is not None:
            n = collect.spec.stage.transitions
            needs.append(Need(("stages", collect.stage_name, "transitions"), f"prior data of {n:,} transitions",
                              n * _row_bytes(obs, act) * BUFFER_COPIES))
    if job.kind == "collect":
        obs, act = _space(_input(job, stage.policy, jobs))
        needs.append(Need(at, f"{COLLECT_ENVS} envs", COLLECT_ENVS * ENV_BYTES))
        needs.append(Need(at + ("transitions",), f"{stage.transitions:,} transitions",
                          stage.transitions * _row_bytes(obs, act) * BUFFER_COPIES))
    return needs


# ---------------------------------------------------------------- the check


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def capacity_problems(jobs: list[Job], runner: RunnerSpec, machine: Machine, known: Mapping[str, Job],
                      spec_where: Where, runner_where: Where) -> list[str]:
    problems = []
    for job in jobs:
        res = runner.resources.get(job.kind)
        cpus, gpus = (res.num_cpus, res.num_gpus) if res else (1.0, 0.0)
        field = ("resources", job.kind)
        if cpus > machine.cpus:
            problems.append(f"{runner_where(field + ('num_cpus',))}: {dotted(field + ('num_cpus',))}: job "
                            f"{job.name!r} asks for {cpus:g} CPUs, {machine.cpus_from} has {machine.cpus:g}")
        if machine.gpus is not None and gpus > machine.gpus:
            problems.append(f"{runner_where(field + ('num_gpus',))}: {dotted(field + ('num_gpus',))}: job "
                            f"{job.name!r} asks for {gpus:g} GPUs, {machine.cpus_from} has {machine.gpus:g}")
        if machine.memory_bytes is None:
            continue
        needs = memory_needs(job, known)
        total = sum(n.bytes for n in needs)
        if total > machine.memory_bytes:
            big = max(needs, key=lambda n: n.bytes)
            parts = ", ".join(f"{n.what}: {_gib(n.bytes)}" for n in sorted(needs, key=lambda n: -n.bytes)
                              if n.bytes >= 2**26)
            problems.append(f"{spec_where(big.path)}: {dotted(big.path)}: job {job.name!r} needs about "
                            f"{_gib(total)} of memory ({parts}), more than the {_gib(machine.memory_bytes)} "
                            "of the machine it runs on")
    return problems


def check_capacity(jobs: list[Job], runner: RunnerSpec, machine: Machine, known: Mapping[str, Job] | None = None,
                   spec_where: Where | None = None, runner_where: Where | None = None) -> None:
    """Raise one line per job that asks for more CPUs / GPUs than `machine` has, or needs more memory.
    `known`: every job of the graph by name (a planner's prior data is its collect job's size)."""
    problems = capacity_problems(jobs, runner, machine, known or {j.name: j for j in jobs},
                                 spec_where or (lambda path: "experiment"),
                                 runner_where or (lambda path: f"runner {runner.name}"))
    if problems:
        raise HilmaUserError(problems)
