"""The experiment: shared robot/physics/gait sections plus a pipeline of stages (jobs) that name each other."""

from __future__ import annotations


from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from hilma.errors import choices
from hilma.spec.algorithm import (AMPSpec, BaselineAlgorithm, ControllerAlgorithm, PlannerAlgorithm,
                                  PPOSpec, RLPDSpec)
from hilma.spec.base import FieldPathError, NonNegFloat, NonNegInt, PositiveFloat, Spec, added_field, tagged_union
from hilma.spec.budget import Budget
from hilma.spec.gait import GaitSpec
from hilma.spec.limits import MAX_EPISODES, EnvCount, Episodes, Transitions
from hilma.spec.observation import ObservationSpec
from hilma.spec.randomization import DynamicsRandomization, RandomizationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.registry import PlannerTask
from hilma.spec.tasks.locomotion import LocomotionTask
from hilma.spec.tasks.navload import NavLoadTask

NAME_PATTERN = r"^[a-z][a-z0-9_\-]*$"
TRAIN_DOMAIN = "train"  # the training simulator, as opposed to a suite name


class StageBase(Spec):
    """What every stage has besides its kind and name."""

    seed: NonNegInt | None = added_field(
        None,
        description="This job's seed; unset = the experiment's. Lets a planner be retrained under other seeds "
        "over the same (cached) controller.",
    )


class StandStage(StageBase):
    """The cheapest real job: the robot standing under PD for a few seconds (proves the runner)."""

    kind: Literal["stand"] = "stand"
    name: str = Field(pattern=NAME_PATTERN)
    duration_s: PositiveFloat = 2.0
    num_envs: EnvCount = 4


class ControllerStage(StageBase):
    """Train the task-independent locomotion controller with PPO (paper Sec. IV)."""

    kind: Literal["train_controller"] = "train_controller"
    name: str = Field(pattern=NAME_PATTERN)
    task: LocomotionTask = LocomotionTask()
    observation: ObservationSpec = ObservationSpec()
    algorithm: ControllerAlgorithm = PPOSpec()
    randomization: RandomizationSpec = RandomizationSpec()
    budget: Budget = Budget(num_envs=256, iterations=3000, checkpoint_every=50)
    eval_suite: str | None = Field(default="controller-tracking", description="Suite run after training.")

    @model_validator(mode="after")
    def _no_symmetry(self):
        _symmetry_is_for_planners(self.algorithm)
        return self


def _symmetry_is_for_planners(algorithm) -> None:
    if getattr(algorithm, "symmetry", None) is not None:
        raise FieldPathError(("algorithm", "symmetry"), "built for PPO planners (train_planner stages) only: the "
                             "mirror of a joint-level observation and action is not")


# A planner stage's default, and the fixed physics of evaluation, collection and target domains.
PLANNER_RANDOMIZATION = RandomizationSpec(dynamics=DynamicsRandomization(enabled=False))


class PlannerStage(StageBase):
    """Train a task planner over a frozen controller (paper Sec. V)."""

    kind: Literal["train_planner"] = "train_planner"
    name: str = Field(pattern=NAME_PATTERN)
    controller: str = Field(description="Name of the train_controller stage whose policy is frozen here.")
    task: PlannerTask = NavLoadTask()
    observation: ObservationSpec = ObservationSpec(history_steps=0, privileged_critic=False)
    algorithm: PlannerAlgorithm
    randomization: RandomizationSpec = Field(
        default=PLANNER_RANDOMIZATION,
        description="[choice] Dynamics randomization of the training sim (domain 'train' only; the task part "
        "does not apply: the planner sets the goals). Default off: the paper randomises the controller's "
        "training, and says nothing of the planner's.",
    )
    budget: Budget = Budget(num_envs=1, env_steps=20_000, checkpoint_every=1000)
    domain: str = Field(default=TRAIN_DOMAIN, description="'train' or a suite name (the target domain).")
    prior_data: str | None = Field(default=None, description="A collect stage (RLPD's base-policy data).")
    init_actor: str | None = added_field(
        None,
        description="[choice] A planner stage, trained by the same kind of learner, whose final actor this planner "
        "starts from (RLPD from the base it fine-tunes: 1,000 online steps then start from the base's behaviour "
        "instead of learning it from 10,000 prior transitions). A PPO planner takes the stage's actor and critic "
        "from its last checkpoint, with a fresh optimizer: a reward changed on a planner that already does the task. "
        "None = fresh networks (the paper's RLPD is 'from scratch').",
    )
    planner_interval: Literal["swing_phase", "policy_step"] = Field(
        default="swing_phase",
        description="Planner acts once per swing phase (T_g/2): Bezier points are per swing, so a faster "
        "planner could change a curve mid-swing.",
    )

    @model_validator(mode="after")
    def _rlpd_needs_prior(self):
        if isinstance(self.algorithm, RLPDSpec) and self.prior_data is None:
            raise ValueError("an rlpd planner needs prior_data: the name of a collect stage")
        if not isinstance(self.algorithm, RLPDSpec) and self.prior_data is not None:
            raise ValueError("prior_data is only used by the rlpd algorithm")
        return self

    @model_validator(mode="before")
    @classmethod
    def _dynamics_says_enabled(cls, data):
        dyn = data.get("randomization", {}).get("dynamics") if isinstance(data, dict) and isinstance(
            data.get("randomization"), dict) else None
        if isinstance(dyn, dict) and "enabled" not in dyn:
            # A planner's default is off, a DynamicsRandomization's own is on: a partial mapping must choose.
            raise FieldPathError(("randomization", "dynamics", "enabled"),
                                 "say true or false: planner stages default to no randomization, and a partial "
                                 "dynamics mapping would otherwise switch every default range on")
        return data

    @model_validator(mode="after")
    def _randomize_training_only(self):
        if self.domain != TRAIN_DOMAIN and self.randomization.dynamics.enabled:
            raise ValueError(f"randomization.dynamics: a planner trained in {self.domain!r} meets that domain's "
                             "physics as it is; set randomization.dynamics.enabled: false")
        drawn = getattr(self.task, "load_floor_friction", None)
        dyn = self.randomization.dynamics
        if drawn is not None and dyn.enabled and dyn.friction.as_tuple() != (1.0, 1.0):
            raise FieldPathError(("task", "load_floor_friction"), "sets the load-floor contact by an explicit pair, "
                                 "which randomization.dynamics.friction does not scale: set that to [1, 1]")
        return self


class CollectStage(StageBase):
    """Roll a trained planner out in a domain and keep its transitions (RLPD's prior data)."""

    kind: Literal["collect"] = "collect"
    name: str = Field(pattern=NAME_PATTERN)
    policy: str = Field(description="Name of the train_planner stage to roll out.")
    domain: str = TRAIN_DOMAIN
    transitions: Transitions = 10_000
    exploration_std: NonNegFloat = added_field(
        0.1,
        description="[choice] Std of the Gaussian noise added to the planner's deterministic actions (in [-1, 1], "
        "then clipped), so that the prior data covers a little around its behaviour. 0 = the policy as "
        "evaluated. The paper does not say.",
    )
    end_on_success: bool = added_field(
        False,
        description="[choice] Roll the policy out in attempts that end when the load reaches the goal "
        "(NavLoadTask.end_on_success), as a Table I attempt does, instead of in the policy's training episodes.",
    )
    num_envs: EnvCount = added_field(
        8,
        description="[choice] Envs rolled out side by side. 8: the collection's data depends on it (which episodes "
        "are in flight when the transitions run out), so the shipped prior data is 8 envs'.",
    )


class MotionDatasetStage(StageBase):
    """Reference trot clips for AMP's discriminator (docs/facts.md#amp), written as a job artifact.

    [choice] From the CPG + IK reference (hilma.gait), not recorded from pretrained:go1_trot walking: the expert
    must not be the HiLMa controller the baselines are compared with (AMP would then imitate HiLMa's own low
    level); the nominal CPG trot is the motion prior HiLMa itself starts from and the reference Motion Tracking
    tracks; AMP was built for kinematic references (retargeted motion capture); and it needs no trained policy or
    simulation, so the clips are exact and cheap. What it lacks: body sway and contact dynamics (the base moves
    exactly at the command, level, at the nominal height)."""

    kind: Literal["motion_dataset"] = "motion_dataset"
    name: str = Field(pattern=NAME_PATTERN)
    source: Literal["cpg_ik"] = "cpg_ik"
    clips: Episodes = Field(default=400, description="Clips, each one command (vx, vy, yaw rate) drawn uniformly "
                            "from the gait's command ranges (the paper's).")
    clip_s: PositiveFloat = Field(default=2.0, le=60.0, description="Length of a clip (4 gait periods at 0.5 s).")
    zero_command_prob: float = Field(default=0.1, ge=0, le=1, description="[choice] Clips trotting in place, as "
                                     "the controller's training goals (TaskRandomization).")


class BaselineStage(StageBase):
    """An end-to-end baseline (Reward Shaping, AMP, Motion Tracking; paper Sec. VI-A1): one PPO policy on joint
    targets at the policy rate, in the controller's training sim (same physics and dynamics randomization) with
    the task's objects, observations and reward (hilma.envs.baseline_navload)."""

    kind: Literal["train_baseline"] = "train_baseline"
    name: str = Field(pattern=NAME_PATTERN)
    task: PlannerTask = NavLoadTask()
    observation: ObservationSpec = ObservationSpec()
    algorithm: BaselineAlgorithm
    randomization: RandomizationSpec = RandomizationSpec()
    budget: Budget = Budget(num_envs=256, iterations=1500)
    motion_dataset: str | None = added_field(
        None, description="AMP: the motion_dataset stage whose clips are the discriminator's expert data.")

    @model_validator(mode="after")
    def _amp_needs_motions(self):
        if isinstance(self.algorithm, AMPSpec) and self.motion_dataset is None:
            raise ValueError("an amp baseline needs motion_dataset: the name of a motion_dataset stage")
        if not isinstance(self.algorithm, AMPSpec) and self.motion_dataset is not None:
            raise ValueError("motion_dataset is only used by the amp baseline")
        _symmetry_is_for_planners(self.algorithm)
        if getattr(self.task, "load_history_steps", 0):
            raise FieldPathError(("task", "load_history_steps"), "a planner observation; the baselines do not take it")
        if getattr(self.task, "load_floor_friction", None) is not None:
            raise FieldPathError(("task", "load_floor_friction"), "a planner's training sim; the baselines' does not "
                                 "draw it (not built)")
        return self


class EvaluateStage(StageBase):
    """Evaluate trained policies on suites (or the training sim) and write the comparison table."""

    kind: Literal["evaluate"] = "evaluate"
    name: str = Field(pattern=NAME_PATTERN)
    policies: tuple[str, ...] = Field(min_length=1, description="Stage names whose policies are evaluated.")
    domains: tuple[str, ...] = Field(default=(TRAIN_DOMAIN,), min_length=1)
    episodes: NonNegInt | None = Field(default=None, le=MAX_EPISODES, description="None = the suite's protocol.")
    train_protocol: str | None = added_field(
        None, description="The suite whose protocol (attempts, goals, timeout, radii) the training sim ('train' in "
        "domains) is evaluated with, in the training sim's own physics; None = the first NavLoad suite used.")
    policy_domains: dict[str, tuple[str, ...]] = added_field(
        {},
        description="Per policy, the domains it is evaluated on where they are not `domains` (each one of "
        "`domains`): Table I evaluates RLPD in its target domain only.",
    )
    layout: Literal["by_domain", "table1"] = added_field(
        "by_domain",
        description="The table written: `by_domain` = one row per policy, a success / time pair per domain; "
        "`table1` = Table I as the paper lays it out (sim-to-sim rows, then the rows of the domain RLPD trained "
        "in; one row per method and domain, the training-sim success and the paper's figures beside).",
    )
    nominal_gait_row: bool = added_field(
        False,
        description="StepOStone suites: a row for the frozen controller's nominal gait (a zero Bezier residual, no "
        "planner; hilma.eval.stepostone.NominalGait) on the same trials after the planners': the floor their rows "
        "are read against.",
    )
    video: Literal["none", "first", "all"] = added_field(
        "none",
        description="A video per (policy, domain) as a job artifact (videos/POLICY_DOMAIN.mp4, also in its MLflow "
        "run): `first` = the suite's first attempt, `all` = every attempt in order, each with the goal drawn and "
        "a text line. [choice] none by default: rendering on a machine without a GPU costs about as much as the "
        "evaluation itself (BENCHMARKS.md, \"Evaluation videos\").",
    )

    @model_validator(mode="after")
    def _policy_domains(self):
        for policy, domains in self.policy_domains.items():
            if policy not in self.policies:
                raise FieldPathError(("policy_domains", policy), f"not one of policies ({', '.join(self.policies)})")
            for domain in domains:
                if domain not in self.domains:
                    raise FieldPathError(("policy_domains", policy), f"{domain!r} is not one of domains "
                                         f"({', '.join(self.domains)})")
        return self

    def domains_of(self, policy: str) -> tuple[str, ...]:
        return self.policy_domains.get(policy, self.domains)


Stage = tagged_union(StandStage, ControllerStage, PlannerStage, CollectStage, MotionDatasetStage, BaselineStage,
                     EvaluateStage)

# Which fields of a stage name other stages, and which stage kinds they may name.
STAGE_REFERENCES: dict[str, dict[str, tuple[str, ...]]] = {
    "train_planner": {"controller": ("train_controller",), "prior_data": ("collect",), "init_actor": ("train_planner",)},
    "collect": {"policy": ("train_planner",)},
    "train_baseline": {"motion_dataset": ("motion_dataset",)},
    "evaluate": {"policies": ("train_controller", "train_planner", "train_baseline")},
}


class Experiment(Spec):
    """A whole experiment. Given the same spec, seed and code, the same numbers come out."""

    name: str = Field(pattern=NAME_PATTERN)
    description: str = ""
    seed: NonNegInt = 0
    robot: RobotSpec = RobotSpec()
    sim: SimSpec = SimSpec()
    gait: GaitSpec = GaitSpec()
    residual: ResidualSpec = ResidualSpec()
    stages: tuple[Stage, ...] = Field(min_length=1)
    sweep: dict[str, Annotated[list[Any], Field(min_length=1)]] = added_field(
        {},
        description="A grid of runs: field path (as `--set` writes it, list items by name) -> the values it "
        "takes. The compiler runs the cartesian product, sharing every job that no swept value changes "
        "(hilma/spec/sweep.py). Empty = one run.",
    )

    @model_validator(mode="after")
    def _sweep_paths(self):
        for path in self.sweep:
            problem = sweep_path_problem(path)
            if problem:
                raise FieldPathError(("sweep", path), problem)
        return self

    @model_validator(mode="after")
    def _references(self):
        by_name: dict[str, str] = {}
        for i, stage in enumerate(self.stages):
            if stage.name in by_name:
                raise FieldPathError(("stages", i, "name"), f"duplicate stage name {stage.name!r}")
            refs = STAGE_REFERENCES.get(stage.kind, {})
            for field, allowed in refs.items():
                value = getattr(stage, field)
                for ref in (value,) if isinstance(value, str) else (value or ()):
                    if ref not in by_name:
                        raise FieldPathError(
                            ("stages", i, field),
                            f"{ref!r} is not an earlier stage" + choices(ref, by_name, "known"),
                        )
                    if by_name[ref] not in allowed:
                        raise FieldPathError(
                            ("stages", i, field),
                            f"{ref!r} is a {by_name[ref]} stage, expected {' or '.join(allowed)}",
                        )
            init = getattr(stage, "init_actor", None)
            if init is not None:
                source = self.stage(init).algorithm
                if isinstance(stage.algorithm, PPOSpec) != isinstance(source, PPOSpec):
                    raise FieldPathError(("stages", i, "init_actor"),
                                         f"{init!r} is trained by {source.kind}, this planner by "
                                         f"{stage.algorithm.kind}: start from a planner of its learner's kind")
            by_name[stage.name] = stage.kind
            rand = getattr(stage, "randomization", None)
            if rand is not None and rand.dynamics.enabled and rand.dynamics.latency_s.high > self.sim.policy_dt_s:
                raise FieldPathError(("stages", i, "randomization", "dynamics", "latency_s"),
                                     f"at most one policy step ({self.sim.policy_dt_s:g} s at sim.policy_hz)")
        return self

    def stage(self, name: str):
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(name)



def sweep_path_problem(path: str) -> str | None:
    """Why a field path cannot be swept (None: it can)."""
    parts = [p for p in path.split(".") if p]
    if not parts:
        return "an empty field path"
    if parts[0] in ("name", "sweep", "extends"):
        return f"{parts[0]} cannot be swept (a sweep is one experiment)"
    if parts[0] == "stages" and (len(parts) < 3 or parts[2] in ("name", "kind")):
        return "sweep a field of a stage (stages.NAME.FIELD), not a stage, its name or its kind"
    return None


def referenced_suites(exp: Experiment) -> list[str]:
    """Suite names an experiment uses (its domains and evaluation suites), in first-use order."""
    names: list[str] = []
    for s in exp.stages:
        candidates: list[str] = []
        if s.kind == "train_controller" and s.eval_suite:
            candidates.append(s.eval_suite)
        if s.kind in ("train_planner", "collect"):
            candidates.append(s.domain)
        if s.kind == "evaluate":
            candidates += list(s.domains) + ([s.train_protocol] if s.train_protocol else [])
        names += [c for c in candidates if c != TRAIN_DOMAIN and c not in names]
    return names
