"""The task registry: task kind -> its spec model, env, reward/termination terms, evaluation protocol, and the
learners built for it. The compiler, the runner, `hilma eval` and `hilma bench` all consult it.

Entries name their env, terms and evaluation by import path (resolved on first use) so that this module
imports only spec models: the layers above (envs, eval) register here without being imported by the layers
below. These paths are hilma's own code, never read from a spec.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from hilma.errors import HilmaUserError, NotImplementedInHilma
from hilma.spec.base import tagged_union
from hilma.spec.tasks.dribble import DribbleTask
from hilma.spec.tasks.locomotion import LocomotionTask
from hilma.spec.tasks.navload import NavLoadTask
from hilma.spec.tasks.stepostone import StepOStoneTask


def _resolve(path: str | None) -> Any:
    if path is None:
        return None
    module, _, attr = path.partition(":")
    mod = importlib.import_module(module)
    return getattr(mod, attr) if attr else mod


@dataclass(frozen=True)
class TaskEntry:
    """One task kind. `None` paths and empty `learners` mean: not built yet (and `issue` says what builds it)."""

    kind: str
    spec: type
    role: str  # "controller" (the task-independent controller) or "planner" (a task planner)
    env: str | None = None  # "module:Class" of the env
    terms_module: str | None = None  # module with REWARD_TERMS (and TERMINATION_TERMS)
    evaluation: str | None = None  # "module:function" running the task's evaluation protocol
    suite_kinds: tuple[str, ...] = ()  # the kinds of suite whose protocols evaluate it
    learners: tuple[str, ...] = ()  # algorithm kinds built for this task
    jobs: str | None = None  # module of its job bodies: run_planner_job (train_planner), run_evaluate_job (evaluate)
    plot: str | None = None  # "module:function" (result, png path, suite) -> None: an evaluation's figure
    table: str | None = None  # "module:function" (results) -> markdown: the table of several evaluations
    issue: str = ""

    def env_class(self):
        return _resolve(self.require(self.env, "env"))

    def terms(self):
        return _resolve(self.terms_module)

    def evaluate(self):
        return _resolve(self.require(self.evaluation, "evaluation"))

    def job(self, name: str):
        """The job body `name` (run_planner_job, run_evaluate_job) of this task's job module."""
        return getattr(_resolve(self.require(self.jobs, "jobs")), name)

    def plot_result(self):
        return _resolve(self.require(self.plot, "evaluation plot"))

    def report_table(self):
        return _resolve(self.require(self.table, "evaluation table"))

    def require(self, path: str | None, what: str) -> str:
        if path is None:
            raise NotImplementedInHilma(f"{self.kind}: {what} not implemented yet ({self.issue})")
        return path

    def unsupported(self, algorithm: str) -> str | None:
        """What a stage of this task with `algorithm` asks for that is not built, or None."""
        if self.env is None:
            return f"{self.kind} {self.role}s ({self.issue})"
        if algorithm not in self.learners:
            return (f"{algorithm} for {self.kind} (built: {', '.join(self.learners) or 'none'}"
                    + (f"; {self.issue}" if self.issue else "") + ")")
        return None


TASKS: dict[str, TaskEntry] = {
    e.kind: e
    for e in (
        TaskEntry("locomotion", LocomotionTask, "controller", env="hilma.envs.controller:ControllerEnv",
                  terms_module="hilma.envs.locomotion_terms", evaluation="hilma.eval.controller:evaluate_controller",
                  suite_kinds=("tracking",), learners=("ppo",)),
        TaskEntry("navload", NavLoadTask, "planner", env="hilma.envs.navload:NavLoadEnv",
                  terms_module="hilma.envs.navload_terms", evaluation="hilma.eval.navload:evaluate_planner",
                  suite_kinds=("navload",), learners=("droq", "rlpd"), jobs="hilma.run.jobs.navload",
                  plot="hilma.eval.navload:plot_result", table="hilma.eval.navload:report_table"),
        TaskEntry("dribble", DribbleTask, "planner", env="hilma.envs.dribble:DribbleEnv",
                  terms_module="hilma.envs.dribble_terms", evaluation="hilma.eval.dribble:evaluate_dribble",
                  suite_kinds=("dribble_tracking", "dribble_uturn"), learners=("ppo",), jobs="hilma.run.jobs.dribble",
                  plot="hilma.eval.dribble:plot_result", table="hilma.eval.dribble:report_table"),
        TaskEntry("stepostone", StepOStoneTask, "planner", env="hilma.envs.stepostone:StepOStoneEnv",
                  terms_module="hilma.envs.stepostone_terms", evaluation="hilma.eval.stepostone:evaluate_stepostone",
                  suite_kinds=("stepostone",), learners=("ppo",), jobs="hilma.run.jobs.stepostone",
                  plot="hilma.eval.stepostone:plot_result", table="hilma.eval.stepostone:report_table"),
    )
}

# The union a planner stage's `task:` validates against, built from the registry's planner tasks.
PlannerTask = tagged_union(*(e.spec for e in TASKS.values() if e.role == "planner"))


@dataclass(frozen=True)
class BaselineEntry:
    """One end-to-end baseline (a `train_baseline` stage's algorithm kind): not a planner task, so it stays out
    of the planner-task union. It trains one policy on joint targets for the planner tasks it names."""

    kind: str  # the algorithm kind (hilma.spec.algorithm.BaselineAlgorithm)
    env: str  # "module:factory" of its training env
    terms_module: str  # module with REWARD_TERMS (its own terms; the task's come from the task's entry)
    evaluation: str  # "module:function" running a task's evaluation protocol on its policy
    tasks: tuple[str, ...]  # planner task kinds it is built for
    needs_motion_data: bool = False  # its stage names a motion_dataset stage

    def env_factory(self):
        return _resolve(self.env)

    def terms(self):
        return _resolve(self.terms_module)

    def evaluate(self):
        return _resolve(self.evaluation)

    def unsupported(self, task: str) -> str | None:
        if task not in self.tasks:
            return f"the {self.kind} baseline on {task} (built for: {', '.join(self.tasks)})"
        return None


BASELINES: dict[str, BaselineEntry] = {
    e.kind: e
    for e in (
        BaselineEntry(kind, env="hilma.envs.baseline_navload:make_baseline_env",
                      terms_module="hilma.envs.baseline_terms", evaluation="hilma.eval.baseline:evaluate_baseline",
                      tasks=("navload",), needs_motion_data=kind == "amp")
        for kind in ("reward_shaping", "amp", "motion_tracking")
    )
}


def baseline_entry(kind: str) -> BaselineEntry:
    try:
        return BASELINES[kind]
    except KeyError:
        raise HilmaUserError(f"unknown baseline kind {kind!r} (known: {', '.join(BASELINES)})") from None


def task_entry(kind: str) -> TaskEntry:
    try:
        return TASKS[kind]
    except KeyError:
        raise HilmaUserError(f"unknown task kind {kind!r} (known: {', '.join(TASKS)})") from None


def planner_task_for_suite(suite_kind: str) -> TaskEntry | None:
    """The planner task whose evaluation protocol a suite of this kind runs."""
    for e in TASKS.values():
        if e.role == "planner" and suite_kind in e.suite_kinds:
            return e
    return None
