"""rsl-rl-lib PPO glue: train config from a PPOSpec, a runner that checkpoints atomically and loads safely."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

from hilma.storage import atomic_torch_save, load_checkpoint
from hilma.tracking import MlflowLogWriter
from hilma.spec.algorithm import PPOSpec


def train_config(alg: PPOSpec, checkpoint_every: int, privileged_critic: bool, tracking_uri: str = "",
                 run_id: str = "", seed: int = 0) -> dict[str, Any]:
    """The nested dict rsl-rl's OnPolicyRunner reads (rsl-rl 5.x layout)."""
    dist = {"class_name": "GaussianDistribution", "init_std": alg.init_noise_std, "std_type": "log"}
    return {
        "seed": seed,
        "num_steps_per_env": alg.num_steps_per_env,
        "save_interval": checkpoint_every,
        "obs_groups": {"actor": ["policy"], "critic": ["policy", "privileged"] if privileged_critic else ["policy"]},
        "actor": {"class_name": "MLPModel", "hidden_dims": list(alg.actor_hidden), "activation": alg.activation,
                  "obs_normalization": alg.obs_normalization, "distribution_cfg": dist},
        "critic": {"class_name": "MLPModel", "hidden_dims": list(alg.critic_hidden), "activation": alg.activation,
                   "obs_normalization": alg.obs_normalization},
        "algorithm": {
            "class_name": "PPO", "num_learning_epochs": alg.num_learning_epochs,
            "num_mini_batches": alg.num_mini_batches, "clip_param": alg.clip_param, "gamma": alg.gamma,
            "lam": alg.lam, "value_loss_coef": alg.value_loss_coef, "entropy_coef": alg.entropy_coef,
            "learning_rate": alg.learning_rate, "max_grad_norm": alg.max_grad_norm, "schedule": alg.schedule,
            "desired_kl": alg.desired_kl,
        },
        "logger": {"class_name": MlflowLogWriter, "tracking_uri": tracking_uri, "run_id": run_id},
        "check_for_nan": True,
    }


class HilmaOnPolicyRunner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints go to one file, written atomically with the previous one kept beside
    it (hilma.storage.atomic_torch_save), and load with weights_only."""

    checkpoint_path: Path | None = None
    on_checkpoint = None  # optional callback(iteration)

    def save(self, path: str, infos: dict | None = None) -> None:
        if self.checkpoint_path is None:
            return
        state = self.alg.save()
        state["iter"] = self.current_learning_iteration + 1  # iterations completed
        state["torch_rng"] = torch.get_rng_state()
        atomic_torch_save(state, self.checkpoint_path)
        if self.on_checkpoint is not None:
            self.on_checkpoint(state["iter"])

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location=None) -> dict:
        return self.load_state(load_checkpoint(Path(path)), load_cfg, strict)

    def load_state(self, state: dict, load_cfg: dict | None = None, strict: bool = True) -> dict:
        """Resume from a checkpoint already read (e.g. by hilma.storage.load_latest_checkpoint)."""
        self.alg.load(state, load_cfg, strict)
        self.current_learning_iteration = int(state["iter"])
        if "torch_rng" in state:
            torch.set_rng_state(state["torch_rng"])
        return {}
