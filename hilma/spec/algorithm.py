"""Learning algorithms: PPO, DroQ, RLPD, and the baselines (reward shaping, AMP, motion tracking)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from hilma.spec.base import (NonNegFloat, NonNegInt, PositiveFloat, PositiveInt, Probability, Spec, added_field,
                              tagged_union)
from hilma.spec.limits import (MAX_BATCH, MAX_ENSEMBLE, MAX_ENV_STEPS, MAX_STEPS_PER_ENV, MAX_UPDATES_PER_STEP,
                               EnvSteps, Hidden, Transitions)

Activation = Literal["elu", "relu", "tanh", "selu", "gelu"]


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
        "dynamics). Off = the paper's DroQ. "
        "Measured once on NavLoad at the shipped budget: 25% training-sim success vs 75% without "
        "(BENCHMARKS.md, \"NavLoad trials\"), so the shipped spec leaves it off.",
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


class RewardShapingSpec(PPOSpec):
    """Baseline: end-to-end PPO with legged_gym's reward set plus the task reward (docs/facts.md#reward-shaping)."""

    kind: Literal["reward_shaping"] = "reward_shaping"  # type: ignore[assignment]
    only_positive_rewards: bool = False


class AMPSpec(PPOSpec):
    """Baseline: adversarial motion prior (AMP_for_hardware settings, docs/facts.md#amp)."""

    kind: Literal["amp"] = "amp"  # type: ignore[assignment]
    discriminator_hidden: Hidden = (1024, 512)
    disc_coef: PositiveFloat = 5.0
    grad_penalty: PositiveFloat = 10.0
    amp_reward_coef: PositiveFloat = 2.0
    task_reward_lerp: Probability = 0.3
    replay_size: Transitions = 1_000_000


class MotionTrackingSpec(PPOSpec):
    """Baseline: the controller without Bezier/CPG commands, trained end to end with the task reward."""

    kind: Literal["motion_tracking"] = "motion_tracking"  # type: ignore[assignment]
    command_source: Literal["fixed_trot", "toward_load"] = "toward_load"


ControllerAlgorithm = tagged_union(PPOSpec, default="ppo")
PlannerAlgorithm = tagged_union(PPOSpec, DroQSpec, RLPDSpec)
BaselineAlgorithm = tagged_union(RewardShapingSpec, AMPSpec, MotionTrackingSpec)
