"""Job kind -> the function that executes it. Kinds without one fail before anything runs."""

from __future__ import annotations

from typing import Any, Callable

from hilma.compile.graph import Job
from hilma.errors import HilmaUserError, NotImplementedInHilma
from hilma.registry import baseline_entry, task_entry
from hilma.run.context import JobContext

Executor = Callable[[JobContext], dict[str, Any]]


def _stand(ctx: JobContext) -> dict[str, Any]:
    from hilma.run.jobs.stand import run_stand_job

    return run_stand_job(ctx)


def _train_controller(ctx: JobContext) -> dict[str, Any]:
    from hilma.run.jobs.controller import run_controller_job

    return run_controller_job(ctx)


def _navload(name: str) -> Executor:
    def run(ctx: JobContext) -> dict[str, Any]:
        from hilma.run.jobs import navload

        return getattr(navload, name)(ctx)

    return run


def _baseline(name: str) -> Executor:
    def run(ctx: JobContext) -> dict[str, Any]:
        from hilma.run.jobs import baseline

        return getattr(baseline, name)(ctx)

    return run


def _train_planner(ctx: JobContext) -> dict[str, Any]:
    """The planner job body of the stage's task (the task registry's `jobs` module)."""
    return task_entry(ctx.stage.task.kind).job("run_planner_job")(ctx)


def evaluated_task(ctx: JobContext) -> str:
    """The planner task of an evaluate job's policies (a baseline's is the task it is built for); NavLoad's
    evaluation takes what is not a planner task's. Policies of two tasks cannot share one evaluation's table."""
    from hilma.store import read_job_spec

    tasks = []
    for name in ctx.stage.policies:
        task = getattr(read_job_spec(ctx.inputs[name].path, name).stage, "task", None)
        if task is not None and task_entry(task.kind).role == "planner" and task.kind not in tasks:
            tasks.append(task.kind)
    if len(tasks) > 1:
        raise HilmaUserError(f"stage {ctx.stage.name}: its policies are of the tasks {', '.join(tasks)}; evaluate "
                             "each task's policies in a stage of their own")
    return tasks[0] if tasks else "navload"


def _evaluate(ctx: JobContext) -> dict[str, Any]:
    return task_entry(evaluated_task(ctx)).job("run_evaluate_job")(ctx)


EXECUTORS: dict[str, Executor] = {
    "stand": _stand,
    "train_controller": _train_controller,
    "train_planner": _train_planner,
    "collect": _navload("run_collect_job"),
    "motion_dataset": _baseline("run_motion_dataset_job"),
    "train_baseline": _baseline("run_baseline_job"),
    "evaluate": _evaluate,
}

# What is not built yet, and which issue builds it.
NOT_IMPLEMENTED: dict[str, str] = {}


def unsupported(job: Job) -> str | None:
    """What a job asks for that is not built yet (the task registry says), so a run fails before it starts."""
    stage = job.spec.stage
    if job.kind == "train_planner":
        return task_entry(stage.task.kind).unsupported(stage.algorithm.kind)
    if job.kind == "train_baseline":
        return baseline_entry(stage.algorithm.kind).unsupported(stage.task.kind)
    return None


def executor_for(job: Job) -> Executor:
    missing = unsupported(job)
    if missing:
        raise NotImplementedInHilma(f"job {job.name!r} (kind {job.kind}): not implemented yet: {missing}")
    if job.kind in EXECUTORS:
        return EXECUTORS[job.kind]
    what = NOT_IMPLEMENTED.get(job.kind, job.kind)
    raise NotImplementedInHilma(f"job {job.name!r} (kind {job.kind}): not implemented yet: {what}")


def check_buildable(jobs: list[Job]) -> None:
    """Fail fast, before any job runs, if a job that must run has no executor."""
    problems = []
    for job in jobs:
        try:
            executor_for(job)
        except NotImplementedInHilma as exc:
            problems += exc.lines
    if problems:
        raise NotImplementedInHilma(problems)
