"""rsl-rl-lib PPO glue: train config from a PPOSpec, a runner that checkpoints atomically and loads safely."""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any, Callable

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.runners import OnPolicyRunner

from hilma.errors import HilmaUserError
from hilma.learn.threads import using_torch_threads
from hilma.storage import NO_ENV_STATE, atomic_torch_save, load_checkpoint, remove_file, set_aside
from hilma.tracking import MlflowLogWriter
from hilma.spec.algorithm import PPOSpec
from hilma.spec.runner import threads_for


class ThreadedUpdatePPO(PPO):
    """rsl-rl's PPO whose update runs on `update_threads` torch threads (PPOSpec.update_threads; None: the
    process's count, as the rollout). A subclass adds to the update in `_update`."""

    def __init__(self, actor, critic, storage, *, update_threads: int | None = None, **kwargs):
        super().__init__(actor, critic, storage, **kwargs)
        self.update_threads = update_threads

    def update(self) -> dict[str, float]:
        with using_torch_threads(self.update_threads):
            return self._update()

    def _update(self) -> dict[str, float]:
        return super().update()


def train_config(alg: PPOSpec, checkpoint_every: int, privileged_critic: bool, tracking_uri: str = "",
                 run_id: str = "", seed: int = 0, num_cpus: float | None = None) -> dict[str, Any]:
    """The nested dict rsl-rl's OnPolicyRunner reads (rsl-rl 5.x layout). `num_cpus`: the job's CPUs, which cap the
    update's threads as they cap the runner's torch_threads (None: no cap)."""
    update_threads = alg.update_threads
    if update_threads is not None and num_cpus is not None:
        update_threads = threads_for(update_threads, num_cpus)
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
            "class_name": ThreadedUpdatePPO, "update_threads": update_threads,
            "num_learning_epochs": alg.num_learning_epochs,
            "num_mini_batches": alg.num_mini_batches, "clip_param": alg.clip_param, "gamma": alg.gamma,
            "lam": alg.lam, "value_loss_coef": alg.value_loss_coef, "entropy_coef": alg.entropy_coef,
            "learning_rate": alg.learning_rate, "max_grad_norm": alg.max_grad_norm, "schedule": alg.schedule,
            "desired_kl": alg.desired_kl,
        },
        "logger": {"class_name": MlflowLogWriter, "tracking_uri": tracking_uri, "run_id": run_id},
        "check_for_nan": True,
    }


def with_depth_actor(cfg: dict[str, Any]) -> dict[str, Any]:
    """train_config's dict with the actor the recurrent depth model (hilma.learn.depth_gru.DepthGRUModel: the
    "depth" group through the CNN and GRU, concatenated with the state, then the actor's MLP). [choice] The critic
    stays an MLP on the state (and the privileged blocks): they hold the stones' geometry the image shows."""
    from hilma.learn.depth_gru import DepthGRUModel

    out = {**cfg, "obs_groups": {**cfg["obs_groups"], "actor": [*cfg["obs_groups"]["actor"], DEPTH_GROUP]}}
    out["actor"] = {**cfg["actor"], "class_name": DepthGRUModel}
    return out


DEPTH_GROUP = "depth"  # the observation group of a depth image, (B, 1, H, W)


def build_ppo_actor(alg: PPOSpec, obs_dim: int, num_actions: int, depth_shape: tuple[int, int] | None = None):
    """An untrained rsl-rl actor with exactly the architecture training builds from `alg` (train_config, with a
    depth image of depth_shape (H, W): with_depth_actor), for loading a trained actor's weights."""
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    cfg = train_config(alg, 1, False)
    groups = {"policy": torch.zeros(1, obs_dim)}
    if depth_shape is not None:
        cfg = with_depth_actor(cfg)
        groups[DEPTH_GROUP] = torch.zeros(1, 1, *depth_shape)
    actor_class, actor_cfg = resolve_class(cfg["actor"])
    dummy = TensorDict(groups, batch_size=[1])
    return actor_class(dummy, {"actor": cfg["obs_groups"]["actor"]}, "actor", num_actions, **actor_cfg)


LEGACY_CHECKPOINT = "ppo.pt"  # one file whose "iter" counted iterations done (the shipped go1_trot's)
KEEP_CHECKPOINTS = 2  # the latest and the one before it, so a corrupt latest still leaves a good state


class StopTraining(Exception):
    """Raised from a checkpoint hook (after the checkpoint is written) to end `learn` early: a wall budget."""


def checkpoint_iteration(path: Path) -> int:
    """Iterations done in a checkpoint file, from its name: rsl-rl's model_{it}.pt is saved after iteration
    `it` (0-based), so it holds it + 1."""
    return int(path.stem.split("_")[1]) + 1


def checkpoints(directory: Path) -> list[Path]:
    """The checkpoints in `directory`, most iterations done first (rsl-rl's model_*.pt, then a legacy ppo.pt)."""
    directory = Path(directory)
    found = sorted(directory.glob("model_*.pt"), key=checkpoint_iteration, reverse=True)
    return found + ([directory / LEGACY_CHECKPOINT] if (directory / LEGACY_CHECKPOINT).exists() else [])


def latest_checkpoint(directory: Path) -> Path | None:
    found = checkpoints(directory)
    return found[0] if found else None


def load_latest_checkpoint(directory: Path, log) -> tuple[Path, dict] | None:
    """The newest readable checkpoint in `directory` and its state; an unreadable one (truncated by a kill or a
    full disk) is set aside as NAME.corrupt-TIME with one line, and the one before it is used. None if none is
    readable: training starts over, with nothing deleted."""
    for path in checkpoints(directory):
        try:
            return path, load_checkpoint(path)
        except HilmaUserError:
            aside = set_aside(path, "corrupt")
            log(f"{path}: unreadable checkpoint, set aside as {aside.name}; trying the one before it")
    return None


class HilmaOnPolicyRunner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints are written atomically where rsl-rl asks (log_dir/model_{it}.pt, every
    save_interval iterations and at the end; the older ones beyond KEEP_CHECKPOINTS removed) and load with
    weights_only. `on_checkpoint(iterations_done)` runs after each save.

    A checkpoint holds all that decides the rest of training, so that a killed and resumed job ends bit-identical
    to one run straight through: rsl-rl's (networks, optimizer with its adaptive learning rate), the torch RNG,
    the env's state (`env.state_dict()`: `learn` then starts from `env.get_observations()` of that very state),
    a recurrent model's hidden state, and the logger's episode buffers (the logged metrics). rsl-rl's rollout
    storage is emptied by every update, so it holds nothing across iterations."""

    on_checkpoint = None
    time_offset_s = 0.0  # seconds trained before this process (rsl-rl's time axis restarts at 0 in each)

    def _logger_state(self) -> dict:
        lg = self.logger
        return {"rewbuffer": list(lg.rewbuffer), "lenbuffer": list(lg.lenbuffer),
                "cur_reward_sum": lg.cur_reward_sum.clone(), "cur_episode_length": lg.cur_episode_length.clone(),
                "tot_timesteps": int(lg.tot_timesteps), "tot_time": float(lg.tot_time)}

    def _load_logger_state(self, state: dict) -> None:
        lg = self.logger
        if state["cur_reward_sum"].shape != lg.cur_reward_sum.shape:
            return  # another number of envs: the episode buffers start afresh
        lg.rewbuffer = deque(state["rewbuffer"], maxlen=lg.rewbuffer.maxlen)
        lg.lenbuffer = deque(state["lenbuffer"], maxlen=lg.lenbuffer.maxlen)
        lg.cur_reward_sum.copy_(state["cur_reward_sum"])
        lg.cur_episode_length.copy_(state["cur_episode_length"])
        lg.tot_timesteps, lg.tot_time = int(state["tot_timesteps"]), float(state["tot_time"])

    def _recurrent_models(self) -> dict[str, Any]:
        return {name: m for name, m in (("actor", self.alg.actor), ("critic", self.alg.critic))
                if getattr(m, "is_recurrent", False)}

    def _memory_state(self) -> dict:
        """A recurrent model's hidden state (a GRU's tensor, an LSTM's pair): the next rollout goes on from it."""
        out = {}
        for name, model in self._recurrent_models().items():
            h = model.get_hidden_state()
            if h is not None:
                out[name] = [t.detach().clone() for t in (h if isinstance(h, tuple) else (h,))]
        return out

    def _load_memory_state(self, memory: dict) -> None:
        for name, model in self._recurrent_models().items():
            if name in memory:
                h = [t.clone() for t in memory[name]]
                model.reset(hidden_state=tuple(h) if len(h) > 1 else h[0])

    def save(self, path: str, infos: dict | None = None) -> None:
        state = self.alg.save()
        state["iter"] = self.current_learning_iteration  # rsl-rl's: the iteration just finished (0-based)
        state["iterations_done"] = self.current_learning_iteration + 1
        state["torch_rng"] = torch.get_rng_state()
        if hasattr(self.env, "state_dict"):
            state["env_state"] = self.env.state_dict()
        state["logger_state"] = self._logger_state()
        memory = self._memory_state()
        if memory:
            state["memory"] = memory
        state["logged_time_s"] = self.time_offset_s + float(self.logger.tot_time)  # where `*/time` keys are
        if isinstance(self.logger.writer, MlflowLogWriter):
            self.logger.writer.flush()  # what the checkpoint holds is logged before it exists
        path = Path(path)
        atomic_torch_save(state, path)
        for old in sorted(path.parent.glob("model_*.pt"), key=checkpoint_iteration)[:-KEEP_CHECKPOINTS]:
            remove_file(old)
        self.logger.save_model(str(path), self.current_learning_iteration)
        if self.on_checkpoint is not None:
            self.on_checkpoint(self.current_learning_iteration + 1)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location=None) -> dict:
        return self.load_state(load_checkpoint(Path(path)), load_cfg, strict)

    def load_state(self, state: dict, load_cfg: dict | None = None, strict: bool = True,
                   log: Callable[[str], None] = print) -> dict:
        """Resume from a checkpoint already read (e.g. by hilma.storage.load_latest_checkpoint). One without the
        env's state (written before it was kept, or not fitting this env) still resumes, said in one `log` line:
        the env then goes on from its state as built (a fresh reset)."""
        env_state = state.get("env_state")
        problem = None
        if env_state is None:
            problem = "written before checkpoints kept it"
        elif not hasattr(self.env, "load_state_dict"):
            problem = "this env cannot restore a state"
        self.alg.load(state, load_cfg, strict)
        if problem is None:
            try:
                self.env.load_state_dict(env_state)
            except (ValueError, KeyError, TypeError, AttributeError) as exc:
                problem = f"it does not fit this env: {exc}"
        if problem is not None:
            log(f"{NO_ENV_STATE} ({problem}); the env starts afresh")
        if "logger_state" in state:
            self._load_logger_state(state["logger_state"])
        # `learn` goes on with the next iteration; a legacy ppo.pt's "iter" counted iterations done.
        self.current_learning_iteration = int(state.get("iterations_done", state["iter"]))
        if "torch_rng" in state:
            torch.set_rng_state(state["torch_rng"])
        self._load_memory_state(state.get("memory", {}))
        # The `*/time` axis logged so far: what the restored logger's own clock (tot_time) does not cover.
        self.time_offset_s = max(0.0, float(state.get("logged_time_s", 0.0)) - float(self.logger.tot_time))
        if isinstance(self.cfg.get("logger"), dict):  # the writer rsl-rl builds in learn() goes on from there
            self.cfg["logger"]["time_offset_s"] = self.time_offset_s
        return {}
