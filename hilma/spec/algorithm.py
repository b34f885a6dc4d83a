"""Learning algorithms: PPO, DroQ, RLPD, and the baselines (reward shaping, AMP, motion tracking)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from hilma.spec.base import (Finite, NonNegFloat, NonNegInt, PositiveFloat, PositiveInt, Probability, Spec,
                              added_field, tagged_union)
from hilma.spec.limits import (MAX_BATCH, MAX_ENSEMBLE, MAX_ENV_STEPS, MAX_STEPS_PER_ENV, MAX_THREADS,
                               MAX_UPDATES_PER_STEP,
                               EnvSteps, Hidden, Transitions)
from hilma.spec.reward import RewardTerm, WithRewardTerms, term

Activation = Literal["elu", "relu", "tanh", "selu", "gelu"]


class SymmetrySpec(Spec):
    """Left-right symmetry in PPO's update, by rsl-rl-lib's Symmetry extension (Mittal et al., ICRA 2024) with the
    planner's mirror (hilma.compile.symmetry): the world reflected across x-z, the diagonal pairs swapped."""

    data_augmentation: bool = Field(
        default=False, description="Every minibatch also holds its mirrored samples (the mirror's observation and "
        "action with the original's advantage and log-probability).")
    mirror_loss_coef: NonNegFloat = Field(
        default=0.0, description="Weight of the mean squared difference between the actor's mean action on a "
        "mirrored observation and the mirror of its mean action on the original. 0: no such loss.")

    @model_validator(mode="after")
    def _does_something(self):
        if not self.data_augmentation and self.mirror_loss_coef == 0:
            raise ValueError("asks for neither data_augmentation nor a mirror_loss_coef above 0; leave symmetry out")
        return self


class PPOSpec(Spec):
    """rsl-rl-lib PPO (legged_gym defaults), network of the paper's controller."""

    kind: Literal["ppo"] = "ppo"
    actor_hidden: Hidden = (128, 64, 32)
    critic_hidden: Hidden = (128, 64, 32)
    activation: Activation = "elu"
    init_noise_std: PositiveFloat = Field(
        default=0.5,
        description="[choice] Start with a small action std: plain PPO for the Go1 plateaued long "
        "(docs/measured.md#learners).",
    )
    obs_normalization: bool = True
    num_steps_per_env: PositiveInt = Field(default=24, le=MAX_STEPS_PER_ENV)
    learning_rate: PositiveFloat = 1e-3
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    desired_kl: PositiveFloat = 0.01
    num_learning_epochs: PositiveInt = 5
    num_mini_batches: PositiveInt = 4
    clip_param: PositiveFloat = 0.2
    gamma: Probability = 0.99
    lam: Probability = 0.95
    value_loss_coef: PositiveFloat = 1.0
    entropy_coef: NonNegFloat = 0.005
    max_grad_norm: PositiveFloat = 1.0
    update_threads: Annotated[int, Field(ge=1, le=MAX_THREADS)] | None = added_field(
        None, description="Torch threads of PPO's update; None: the runner's torch_threads, as the rollout. The env "
        "does not step during the update, so its cores are free then; results depend on the count.")
    symmetry: SymmetrySpec | None = added_field(
        None, description="[choice] Left-right symmetry in the update (PPO planners of tasks with a mirror, "
        "hilma.compile.symmetry): a policy that sets both diagonal pairs' swing curves to one side walks sideways, "
        "which a mirror-symmetric policy does not do in a symmetric situation. None: rsl-rl's PPO as it is.")


class DroQSpec(Spec):
    """DroQ (SAC + dropout/LayerNorm Q ensemble); networks from paper Sec. V-B3, rest from WITP."""

    kind: Literal["droq"] = "droq"
    actor_hidden: Hidden = (128, 64)
    actor_activations: tuple[Activation, ...] = ("relu", "tanh")
    critic_hidden: Hidden = (256, 128)
    critic_dropout: Probability = 0.01
    critic_layer_norm: bool = True
    num_qs: PositiveInt = Field(default=2, le=MAX_ENSEMBLE)
    num_min_qs: PositiveInt = 2
    utd_ratio: PositiveInt = Field(default=20, le=MAX_UPDATES_PER_STEP)
    actor_steps_per_update: PositiveInt = added_field(
        1,
        description="[choice] Actor (and temperature) steps per update, each on one of the utd_ratio critic "
        "minibatches (at most utd_ratio). WITP and RLPD: 1. A policy trained from scratch in 1,000 RLPD steps "
        "otherwise gets only 1,000 actor steps.",
    )
    bc_weight: NonNegFloat = added_field(
        0.0,
        description="[choice] A behaviour-cloning term in the actor loss: bc_weight * mean|Q| * the mean squared "
        "distance of the policy's deterministic action from the batch's actions (TD3+BC's form, whose alpha "
        "2.5 is bc_weight 0.4; the mean|Q| factor makes it independent of the reward scale). Keeps a policy "
        "learned mostly from prior data near the actions the critic has seen. 0 = the paper's DroQ and RLPD.",
    )
    batch_size: PositiveInt = Field(default=256, le=MAX_BATCH)
    actor_lr: PositiveFloat = 3e-4
    critic_lr: PositiveFloat = 3e-4
    temperature_lr: PositiveFloat = 3e-4
    tau: PositiveFloat = 0.005
    gamma: Probability = 0.99
    init_temperature: PositiveFloat = 0.1
    target_entropy: float | None = Field(default=None, description="None = -dim(A)/2.")
    warmup_steps: EnvSteps = 1000
    buffer_size: Transitions = 200_000
    mirror_augmentation: bool = added_field(
        False,
        description="[choice] Replace each sampled transition by its left-right mirror with probability 1/2 "
        "(hilma.compile.symmetry; exact for observations and actions, approximate for the frozen controller's "
        "dynamics). Off = the paper's DroQ; the shipped spec leaves it off (BENCHMARKS.md, \"NavLoad trials\", has "
        "why).",
    )

    @model_validator(mode="after")
    def _shapes(self):
        if self.actor_steps_per_update > self.utd_ratio:
            raise ValueError("actor_steps_per_update must be <= utd_ratio (each uses one critic minibatch)")
        if len(self.actor_activations) != len(self.actor_hidden):
            raise ValueError("actor_activations needs one activation per actor_hidden layer")
        if self.num_min_qs > self.num_qs:
            raise ValueError("num_min_qs must be <= num_qs")
        return self


class RLPDSpec(DroQSpec):
    """RLPD: a new DroQ agent in the target domain, each batch offline_ratio prior data (paper: 70:30)."""

    kind: Literal["rlpd"] = "rlpd"  # type: ignore[assignment]
    offline_ratio: Probability = 0.7
    online_steps: EnvSteps = Field(default=1000, description="Planner steps in the target domain (paper).")
    prior_updates: Annotated[NonNegInt, Field(le=MAX_ENV_STEPS)] = added_field(
        0,
        description="[choice] Updates (each utd_ratio critic steps and one actor step) on the prior data alone "
        "before the first online step. RLPD and the paper: 0, every update mixes in online data. A new policy "
        "otherwise gets only online_steps updates to learn from the prior data.",
    )


class TowardLoadCommand(Spec):
    """[choice] The heuristic base command of the baselines (docs/facts.md#reward-shaping): NavLoad has no
    velocity command, so the velocity-tracking terms (and Motion Tracking's CPG reference) are fed one that
    walks to the point `behind_load_m` behind the load on the line from the goal through the load (round the load
    if it is in the way), then pushes the load toward the goal, slowing down to zero at it
    (hilma.envs.baseline_terms.toward_load_command)."""

    behind_load_m: PositiveFloat = Field(
        default=0.4, description="Base centre to load centre when pushing: 0.19 m half trunk + 0.125 m half load "
        "+ ~0.09 m for the front feet.")
    switch_radius_m: PositiveFloat = Field(default=0.25, description="Within this of that point: push.")
    clearance_m: PositiveFloat = Field(default=0.3, description="A straight way to the point that passes this close "
                                       "to the load's centre goes round it instead ...")
    detour_m: PositiveFloat = Field(default=0.6, description="... by a waypoint this far beside the load.")
    approach_speed_m_s: PositiveFloat = 0.6
    push_speed_m_s: PositiveFloat = 0.3
    slow_down_m: PositiveFloat = Field(default=0.3, description="The push slows linearly to 0 within this of "
                                       "the goal.")
    stop_m: PositiveFloat = Field(default=0.02, description="The load this close to the goal: stand still (zero "
                                  "command).")
    position_gain_per_s: PositiveFloat = 1.5
    heading_gain_per_s: PositiveFloat = Field(default=0.5, description="legged_gym's heading command: "
                                              "clip(0.5 wrap(psi_des - psi), yaw-rate range).")


class BaselinePPOSpec(PPOSpec, WithRewardTerms):
    """What the three end-to-end baselines share: PPO at 50 Hz on joint targets, their own reward terms (per
    policy step, hilma.envs.baseline_terms) added to the task's, and the heuristic command.

    [choice] Networks and PPO settings are the controller's (the paper's MLP [128, 64, 32] ELU, legged_gym's PPO),
    so that the methods differ in what they are rewarded for; AMP_for_hardware's actor and critic are
    [512, 256, 128] (set actor_hidden / critic_hidden for those)."""

    command: TowardLoadCommand = TowardLoadCommand()

    @classmethod
    def terms_module(cls):
        from hilma.registry import baseline_entry  # the registry imports spec models: resolve at call time

        return baseline_entry(cls.model_fields["kind"].default).terms()


# legged_gym's scales are per second (multiplied by dt = 0.02 s); these are per policy step (LG scale x 0.02).
LG_DT = 0.02


def _legged_gym_terms() -> dict[str, RewardTerm]:
    """legged_gym's reward set with its scales (LeggedRobotCfg, A1 overrides: torques, dof_pos_limits,
    base_height target), docs/facts.md#reward-shaping; weight 0 = off in legged_gym (kept so a spec can
    switch it on by its name)."""
    return {
        "tracking_lin_vel": term(1.0 * LG_DT, sigma_m2_s2=0.25),
        "tracking_ang_vel": term(0.5 * LG_DT, sigma_rad2_s2=0.25),
        "lin_vel_z": term(-2.0 * LG_DT),
        "ang_vel_xy": term(-0.05 * LG_DT),
        "orientation": term(0.0),
        "torques": term(-2e-4 * LG_DT),  # A1; LeggedRobotCfg -1e-5
        "dof_vel": term(0.0),
        "dof_acc": term(-2.5e-7 * LG_DT),
        "base_height": term(0.0, target_m=0.25),
        "feet_air_time": term(1.0 * LG_DT, target_s=0.5, min_command_m_s=0.1),
        "collision": term(-1.0 * LG_DT),
        "action_rate": term(-0.01 * LG_DT),
        "stand_still": term(0.0, min_command_m_s=0.1),
        "dof_pos_limits": term(-10.0 * LG_DT, soft_ratio=0.9),  # A1
    }


class RewardShapingSpec(BaselinePPOSpec):
    """Baseline: end-to-end PPO with legged_gym's reward set plus the task reward (docs/facts.md#reward-shaping)."""

    kind: Literal["reward_shaping"] = "reward_shaping"  # type: ignore[assignment]
    only_positive_rewards: bool = Field(
        default=False,
        description="legged_gym's clip of the sum at >= 0, applied to its own terms; the task terms are added after "
        "it (move_load is often negative).")
    rewards: dict[str, RewardTerm] = Field(
        default_factory=_legged_gym_terms,
        description="[choice] The velocity-tracking terms are kept and fed the heuristic `command` (toward the "
        "load, then pushing it): legged_gym's set is built around a command (tracking is its only positive "
        "locomotion term; feet_air_time and stand_still are gated by it), and without one its cheapest optimum "
        "is standing still while the task reward is still rare. Weight 0 switches a term off.")


class AMPSpec(BaselinePPOSpec):
    """Baseline: adversarial motion prior (AMP_for_hardware settings, docs/facts.md#amp)."""

    kind: Literal["amp"] = "amp"  # type: ignore[assignment]
    discriminator_hidden: Hidden = (1024, 512)
    disc_coef: PositiveFloat = 5.0
    grad_penalty: PositiveFloat = 10.0
    amp_reward_coef: PositiveFloat = 2.0
    task_reward_lerp: Probability = 0.3
    replay_size: Transitions = 1_000_000
    disc_weight_decay: tuple[NonNegFloat, NonNegFloat] = Field(
        default=(1e-3, 1e-1), description="Adam weight decay of the discriminator's trunk and head (Tworpitz/"
        "AMP_for_hardware amp_ppo.py).")
    update_threads: Annotated[int, Field(ge=1, le=MAX_THREADS)] = Field(
        default=2, description="[choice] Torch threads of the PPO and discriminator updates: the env is idle then, and "
        "the discriminator's steps are most of an AMP iteration (BENCHMARKS.md, \"Baseline updates on two torch "
        "threads\"). The rollout keeps the runner's torch_threads.")
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            "tracking_lin_vel": term(1.5, sigma_m2_s2=0.25),
            "tracking_ang_vel": term(0.5, sigma_rad2_s2=0.25),
        },
        description="AMP_for_hardware's task reward: the two tracking terms only (1.5 and 0.5 per step), here of "
        "the heuristic `command`; the NavLoad terms are added to them. Every regulariser is 0 (the style reward "
        "regularises).")


def _motion_tracking_terms() -> dict[str, RewardTerm]:
    """The controller's reward (LocomotionTask) without its command-tracking terms: nominal-CPG toe tracking
    and the base penalties (docs/facts.md#motion-tracking)."""
    return {
        "foot_tracking": term(2.0, sigma_per_m=15.0),
        "ang_vel_xy": term(-0.05),
        "lin_vel_z": term(-1.0),
        "orientation": term(-1.0),  # legged_gym's |g_xy|^2 (= roll^2 + pitch^2 for small angles)
        "base_height": term(-20.0, target_m=0.285),
        "action_rate": term(-0.005),
        "torques": term(-1e-5),
    }


class MotionTrackingSpec(BaselinePPOSpec):
    """Baseline: the controller without Bezier/CPG commands, trained end to end with the task reward."""

    kind: Literal["motion_tracking"] = "motion_tracking"  # type: ignore[assignment]
    command_source: Literal["fixed_trot", "toward_load"] = Field(
        default="toward_load",
        description="[choice] What drives the nominal CPG reference xi_n (the paper does not say): the heuristic "
        "`command`, or `fixed_command`.")
    fixed_command: tuple[Finite, Finite, Finite] = Field(
        default=(0.3, 0.0, 0.0), description="command_source fixed_trot: (vx, vy, yaw rate) of the reference.")
    rewards: dict[str, RewardTerm] = Field(default_factory=_motion_tracking_terms)


ControllerAlgorithm = tagged_union(PPOSpec, default="ppo")
PlannerAlgorithm = tagged_union(PPOSpec, DroQSpec, RLPDSpec)
BaselineAlgorithm = tagged_union(RewardShapingSpec, AMPSpec, MotionTrackingSpec)
