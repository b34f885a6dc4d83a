"""A trained end-to-end baseline's actor: rebuilt from its job spec, weights loaded with weights_only, deterministic."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tensordict import TensorDict

from hilma.compile import spaces
from hilma.errors import HilmaUserError
from hilma.learn.controller_policy import ACTOR_FILE, load_weights
from hilma.spec.experiment import BaselineStage
from hilma.spec.job import JobSpec




def baseline_stage(spec: JobSpec, ref: str = "policy") -> BaselineStage:
    if not isinstance(spec.stage, BaselineStage):
        raise HilmaUserError(f"{ref}: job kind {spec.kind!r} is not a baseline (train_baseline) job")
    return spec.stage


def baseline_obs_dim(spec: JobSpec) -> int:
    stage = baseline_stage(spec)
    return spaces.baseline_obs_layout(stage.task, spec.robot, stage.observation,
                                      stage.algorithm.kind == "motion_tracking").size


def build_baseline_actor(spec: JobSpec, ref: str = "policy"):
    """An untrained rsl-rl MLPModel with exactly the architecture training built (hilma.learn.ppo.train_config)."""
    from hilma.learn.ppo import build_ppo_actor

    stage = baseline_stage(spec, ref)
    return build_ppo_actor(stage.algorithm, baseline_obs_dim(spec), len(spec.robot.joint_names))


def load_baseline(job_dir: Path, spec: JobSpec, ref: str | None = None,
                  weights: Path | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic act function (obs (N, obs_dim) -> joint-target actions (N, 12)) of the baseline job in
    `job_dir` (whose typed spec is `spec`); `weights`: one of its rsl-rl checkpoints instead of its exported actor."""
    ref = ref or str(job_dir)
    actor = load_weights(build_baseline_actor(spec, ref), weights or Path(job_dir) / ACTOR_FILE, ref)

    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        with torch.inference_mode():
            return actor(TensorDict({"policy": x}, batch_size=[x.shape[0]])).numpy()

    return act
