"""A trained planner's actor: DroQ / RLPD (saved with its sizes) or PPO (rsl-rl's MLP, exported as the controller's
is), rebuilt from its job spec, deterministic."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hilma.compile import spaces
from hilma.learn.networks import TanhGaussianActor
from hilma.spec.algorithm import DroQSpec, PPOSpec
from hilma.spec.job import JobSpec
from hilma.storage import atomic_torch_save, load_checkpoint

PLANNER_FILE = "policy/planner.pt"


def save_planner(path: Path, actor: torch.nn.Module, obs_dim: int, act_dim: int) -> None:
    atomic_torch_save({"actor_state_dict": actor.state_dict(), "obs_dim": obs_dim, "act_dim": act_dim}, path)


def load_planner(job_dir: Path, spec: JobSpec, weights: Path | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic act function of the planner job in `job_dir` (whose typed spec is `spec`); `weights`: a
    PPO planner's checkpoint to load instead of its exported actor."""
    alg = spec.stage.algorithm
    if isinstance(alg, PPOSpec):
        return _load_ppo_planner(job_dir, spec, alg, weights)
    if not isinstance(alg, DroQSpec):  # RLPDSpec is a DroQSpec
        raise NotImplementedError(f"loading a {alg.kind} planner")
    if weights is not None:
        raise NotImplementedError(f"loading a {alg.kind} planner from a checkpoint")
    state = load_checkpoint(Path(job_dir) / PLANNER_FILE)
    actor = TanhGaussianActor(int(state["obs_dim"]), int(state["act_dim"]), alg.actor_hidden, alg.actor_activations)
    actor.load_state_dict(state["actor_state_dict"])
    actor.eval()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return actor.deterministic(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    return act


def _load_ppo_planner(job_dir: Path, spec: JobSpec, alg: PPOSpec,
                      weights: Path | None) -> Callable[[np.ndarray], np.ndarray]:
    """A PPO planner's actor (policy/actor.pt, as train_and_export writes it): the Gaussian's mean."""
    from tensordict import TensorDict

    actor = load_ppo_planner_actor(job_dir, spec, alg, weights)

    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        with torch.inference_mode():
            return actor(TensorDict({"policy": x}, batch_size=[x.shape[0]])).numpy()

    return act


def load_ppo_planner_actor(job_dir: Path, spec: JobSpec, alg: PPOSpec, weights: Path | None = None) -> torch.nn.Module:
    """A PPO planner's rsl-rl actor (policy/actor.pt, or the rsl-rl checkpoint `weights`: both hold
    "actor_state_dict") as training built it: an MLPModel, or with a depth camera the recurrent DepthGRUModel
    (called on a TensorDict with the "depth" group; its GRU state lives in it: `reset(dones)` clears it at episode
    ends). Deterministic (the Gaussian's mean), in eval mode."""
    from hilma.learn.controller_policy import ACTOR_FILE, load_weights
    from hilma.learn.ppo import build_ppo_actor

    stage = spec.stage
    obs_dim = spaces.planner_obs_layout(stage.task, stage.observation).size
    depth = stage.observation.depth
    actor = build_ppo_actor(alg, obs_dim, spaces.planner_action_layout().size,
                            None if depth is None else (depth.height, depth.width))
    return load_weights(actor, weights or Path(job_dir) / ACTOR_FILE, str(job_dir)).eval()
