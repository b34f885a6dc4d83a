"""A trained planner's actor (DroQ / RLPD): saved with its sizes, rebuilt from its job spec, deterministic."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hilma.learn.networks import TanhGaussianActor
from hilma.spec.algorithm import DroQSpec
from hilma.spec.job import JobSpec
from hilma.storage import atomic_torch_save, load_checkpoint

PLANNER_FILE = "policy/planner.pt"


def save_planner(path: Path, actor: torch.nn.Module, obs_dim: int, act_dim: int) -> None:
    atomic_torch_save({"actor_state_dict": actor.state_dict(), "obs_dim": obs_dim, "act_dim": act_dim}, path)


def load_planner(job_dir: Path, spec: JobSpec) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic act function of the planner job in `job_dir` (whose typed spec is `spec`)."""
    alg = spec.stage.algorithm
    if not isinstance(alg, DroQSpec):  # RLPDSpec is a DroQSpec
        raise NotImplementedError(f"loading a {alg.kind} planner")
    state = load_checkpoint(Path(job_dir) / PLANNER_FILE)
    actor = TanhGaussianActor(int(state["obs_dim"]), int(state["act_dim"]), alg.actor_hidden, alg.actor_activations)
    actor.load_state_dict(state["actor_state_dict"])
    actor.eval()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return actor.deterministic(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    return act
