"""The controller's actor: rebuilt from its job spec, weights loaded with weights_only, deterministic inference."""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from hilma.compile import spaces
from hilma.errors import HilmaUserError
from hilma.spec.experiment import ControllerStage
from hilma.spec.job import JobSpec
from hilma.storage import load_checkpoint

ACTOR_FILE = "policy/actor.pt"
CRITIC_FILE = "policy/critic.pt"  # a PPO job's final critic: where a fine-tuning stage starts (init_actor)


def controller_stage(spec: JobSpec, ref: str = "policy") -> ControllerStage:
    if not isinstance(spec.stage, ControllerStage):
        raise HilmaUserError(f"{ref}: job kind {spec.kind!r} is not a controller (train_controller) job")
    return spec.stage


def build_actor(spec: JobSpec, ref: str = "policy"):
    """An untrained rsl-rl MLPModel with exactly the architecture training built (hilma.learn.ppo.train_config)."""
    from hilma.learn.ppo import build_ppo_actor

    stage = controller_stage(spec, ref)
    obs_dim = spaces.controller_actor_layout(spec.robot, stage.observation).size
    return build_ppo_actor(stage.algorithm, obs_dim, len(spec.robot.joint_names))


class ControllerPolicy:
    """Deterministic inference: obs (TensorDict with group "policy", or an (N, obs_dim) tensor) -> actions."""

    def __init__(self, actor, name: str, job_dir: Path | None = None):
        self.actor = actor.to("cpu").eval()
        self.name = name
        self.job_dir = job_dir
        self.obs_dim = actor.obs_dim

    def __call__(self, obs) -> torch.Tensor:
        if isinstance(obs, torch.Tensor):
            obs = TensorDict({"policy": obs.float()}, batch_size=[obs.shape[0]])
        with torch.inference_mode():
            return self.actor(obs)  # MLPModel: deterministic output (distribution mean) by default


def load_actor(spec: JobSpec, weights: Path, ref: str = "policy"):
    """Rebuild the actor and load its state dict with torch.load(weights_only=True); never TorchScript."""
    return load_weights(build_actor(spec, ref), weights, ref)


def load_weights(actor, weights: Path, ref: str = "policy"):
    """`actor` with the "actor_state_dict" of `weights` (torch.load(weights_only=True)), in eval mode; every
    failure is one line naming `ref`."""
    try:
        state = load_checkpoint(weights)
    except HilmaUserError as exc:
        raise HilmaUserError(f"{ref}: {exc.lines[0]}") from None
    if not isinstance(state, dict) or "actor_state_dict" not in state:
        raise HilmaUserError(f"{ref}: {weights} holds no actor_state_dict")
    try:
        actor.load_state_dict(state["actor_state_dict"], strict=True)
    except RuntimeError as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HilmaUserError(f"{ref}: weights in {weights.name} do not fit the network in spec.json ({detail})") \
            from None
    return actor.eval()
