"""AMP (Escontrela et al. 2022, AMP_for_hardware; docs/facts.md#amp) on rsl-rl-lib 5.5's PPO, and its reference
motions from the CPG + IK trot.

Why not the `amp-rsl-rl` package (PyPI 2.2.3): it imports with rsl-rl-lib 5.5.1 (it pins rsl-rl-lib >= 3.0 and
shims 3.x-5.x), but (1) its discriminator is GAIL's (BCE, reward softplus(D)) or a WGAN, not AMP_for_hardware's
least-squares one with r = max(0, 1 - 0.25 (D - 1)^2), and its penalty is R1's 0.5 lambda |grad|^2; AMPSpec's
fields describe AMP_for_hardware's; (2) its runner is its own class, not rsl-rl's OnPolicyRunner: it needs an
IsaacLab-style env (`env.cfg.sim.dt`, `env.cfg.decimation`, an observation group "amp") and writes its own
checkpoints and logs, so hilma's atomic checkpoints, resume and MLflow writer would not apply; (3) its expert data
are pickled .npy dicts of humanoid motion (root quaternion, joint positions; base angular velocities stored as
zeros), loaded with allow_pickle. So this module plugs a discriminator into rsl-rl's own PPO instead:

- `AMPPPO` (rsl-rl's PPO as `hilma.learn.ppo.ThreadedUpdatePPO`): each env step, the style reward of the env's
  transition (s_t, s_t+1) (`extras["amp"]`) is mixed with the task reward, r = (1 - lerp) r_style + lerp r_task,
  and the transition goes into the policy replay buffer; after each PPO update, as many discriminator steps as PPO
  minibatches, each on a PPO-minibatch-sized batch of policy transitions and of expert transitions
  (AMP_for_hardware's sizes). Its state (discriminator, optimizer, normaliser) is in rsl-rl's checkpoints.
- The discriminator: an MLP (ReLU) on the normalised (s, s'); one running normaliser for expert and policy data.
  Least-squares loss 0.5 [(D(expert) - 1)^2 + (D(policy) + 1)^2] plus lambda E|grad_x D(expert)|^2, times disc_coef;
  Adam with weight decay on the trunk and the head, at PPO's (adaptive) learning rate.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch
from torch import nn
from rsl_rl.modules.normalization import EmpiricalNormalization

from hilma.gait.cpg import gait_phase, nominal_foot_targets
from hilma.gait.go1 import NEUTRAL_FOOT_XY
from hilma.gait.kinematics import foot_positions_base, footprint_to_base, joint_targets_from_feet
from hilma.learn.ppo import ThreadedUpdatePPO
from hilma.storage import atomic_write_bytes

MOTIONS_FILE = "motions.npz"


# ---------------------------------------------------------------- the discriminator's maths


def lsgan_loss(d_expert: torch.Tensor, d_policy: torch.Tensor) -> torch.Tensor:
    """AMP's least-squares loss: 0.5 [MSE(D(expert), +1) + MSE(D(policy), -1)]."""
    return 0.5 * (torch.mean((d_expert - 1.0) ** 2) + torch.mean((d_policy + 1.0) ** 2))


def gradient_penalty(d_expert: torch.Tensor, x_expert: torch.Tensor, coef: float) -> torch.Tensor:
    """coef * E |grad_x D(x)|^2 on the (normalised) expert inputs only: d_expert = D(x_expert), x_expert a tensor
    that requires grad (`expert_input`), so the loss and the penalty share one forward of the expert batch."""
    grad = torch.autograd.grad(d_expert.sum(), x_expert, create_graph=True)[0]
    return coef * grad.pow(2).sum(dim=1).mean()


def expert_input(x: torch.Tensor) -> torch.Tensor:
    """The expert batch as the penalty's leaf: cut from the normaliser's graph, requiring grad."""
    return x.detach().requires_grad_(True)


def style_reward(d: torch.Tensor, coef: float) -> torch.Tensor:
    """r_style = coef * max(0, 1 - 0.25 (D - 1)^2): D = +1 (expert-like) pays coef, D <= -1 pays 0."""
    return coef * torch.clamp(1.0 - 0.25 * (d - 1.0) ** 2, min=0.0)


def lerp_reward(style: torch.Tensor, task: torch.Tensor, task_lerp: float) -> torch.Tensor:
    """r = (1 - task_lerp) r_style + task_lerp r_task (AMP_for_hardware's amp_task_reward_lerp)."""
    return (1.0 - task_lerp) * style + task_lerp * task


class AMPDiscriminator(nn.Module):
    """D(s, s'): a ReLU MLP on the normalised transition, one linear output."""

    def __init__(self, state_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.state_dim = state_dim
        self.normalizer = EmpiricalNormalization(shape=[state_dim])
        layers, width = [], 2 * state_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(width, 1)

    def normalized_input(self, s: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.normalizer(s), self.normalizer(s_next)], dim=-1)

    def from_normalized(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(x)).squeeze(-1)

    def forward(self, s: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        return self.from_normalized(self.normalized_input(s, s_next))


class TransitionReplay:
    """A ring buffer of policy transitions (s, s'), uniform sampling with torch's global generator."""

    def __init__(self, capacity: int, state_dim: int):
        self.s = torch.zeros(capacity, state_dim)
        self.s_next = torch.zeros(capacity, state_dim)
        self.capacity, self.size, self.pos = capacity, 0, 0

    def insert(self, s: torch.Tensor, s_next: torch.Tensor) -> None:
        k = s.shape[0]
        idx = (self.pos + torch.arange(k)) % self.capacity
        self.s[idx] = s
        self.s_next[idx] = s_next
        self.pos = (self.pos + k) % self.capacity
        self.size = min(self.size + k, self.capacity)

    def sample(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.randint(0, self.size, (n,))
        return self.s[idx], self.s_next[idx]


# ---------------------------------------------------------------- rsl-rl PPO with a motion prior


class AMPPPO(ThreadedUpdatePPO):
    """rsl-rl's PPO with AMP's style reward and discriminator (see the module docstring). `amp_cfg` (from
    amp_algorithm_cfg): state_dim, expert_file, hidden, disc_coef, grad_penalty, amp_reward_coef,
    task_reward_lerp, replay_size, weight_decay (trunk, head). The update runs on update_threads. The runner's
    Train/mean_reward stays the task reward; the style reward is logged as Loss/amp_style_reward."""

    def __init__(self, actor, critic, storage, *, amp_cfg: dict, **kwargs):
        super().__init__(actor, critic, storage, **kwargs)
        c = amp_cfg
        self.amp_cfg = c
        self.discriminator = AMPDiscriminator(int(c["state_dim"]), tuple(c["hidden"])).to(self.device)
        wd_trunk, wd_head = c["weight_decay"]
        self.disc_optimizer = torch.optim.Adam(
            [{"params": self.discriminator.trunk.parameters(), "weight_decay": wd_trunk},
             {"params": self.discriminator.head.parameters(), "weight_decay": wd_head}], lr=self.learning_rate)
        self.expert_s, self.expert_next = load_expert_transitions(Path(c["expert_file"]), int(c["state_dim"]))
        self.replay = TransitionReplay(int(c["replay_size"]), int(c["state_dim"]))
        self._style = [0.0, 0.0, 0]  # sums of style and task reward over the rollout, and the count

    def process_env_step(self, obs, rewards, dones, extras) -> None:
        s, s_next = extras["amp"]
        d = self.discriminator(s.to(self.device), s_next.to(self.device))
        style = style_reward(d, self.amp_cfg["amp_reward_coef"])
        self._style[0] += float(style.mean())
        self._style[1] += float(rewards.mean())
        self._style[2] += 1
        self.replay.insert(s, s_next)
        super().process_env_step(obs, lerp_reward(style, rewards, self.amp_cfg["task_reward_lerp"]), dones, extras)

    def discriminator_step(self, pol: tuple[torch.Tensor, torch.Tensor],
                           exp: tuple[torch.Tensor, torch.Tensor]) -> dict[str, float]:
        """One discriminator step on a batch of policy and of expert transitions; then the normaliser learns both."""
        disc = self.discriminator
        x_pol, x_exp = disc.normalized_input(*pol), expert_input(disc.normalized_input(*exp))
        d_pol, d_exp = disc.from_normalized(x_pol), disc.from_normalized(x_exp)
        amp_loss = lsgan_loss(d_exp, d_pol)
        grad_pen = gradient_penalty(d_exp, x_exp, self.amp_cfg["grad_penalty"])
        loss = self.amp_cfg["disc_coef"] * (amp_loss + grad_pen)
        for group in self.disc_optimizer.param_groups:
            group["lr"] = self.learning_rate  # PPO's adaptive rate: one Adam over both, as in AMP_for_hardware
        self.disc_optimizer.zero_grad()
        loss.backward()
        self.disc_optimizer.step()
        with torch.no_grad():
            disc.normalizer.update(torch.cat([pol[0], exp[0]]))
        return {"amp": amp_loss.item(), "amp_grad_pen": grad_pen.item(), "amp_d_policy": d_pol.mean().item(),
                "amp_d_expert": d_exp.mean().item()}

    def _update(self) -> dict[str, float]:
        batch = self.storage.num_envs * self.storage.num_transitions_per_env // self.num_mini_batches
        losses = super()._update()
        sums: dict[str, float] = {}
        steps = self.num_learning_epochs * self.num_mini_batches
        for _ in range(steps):
            idx = torch.randint(0, self.expert_s.shape[0], (batch,))
            out = self.discriminator_step(self.replay.sample(batch), (self.expert_s[idx], self.expert_next[idx]))
            for k, v in out.items():
                sums[k] = sums.get(k, 0.0) + v / steps
        style_sum, task_sum, count = self._style
        self._style = [0.0, 0.0, 0]
        return {**losses, **sums, "amp_style_reward": style_sum / max(count, 1),
                "amp_task_reward": task_sum / max(count, 1)}

    def train_mode(self) -> None:
        super().train_mode()
        self.discriminator.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.discriminator.eval()

    def save(self) -> dict:
        state = super().save()
        state["discriminator_state_dict"] = self.discriminator.state_dict()
        state["disc_optimizer_state_dict"] = self.disc_optimizer.state_dict()
        return state

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        out = super().load(loaded_dict, load_cfg, strict)
        if "discriminator_state_dict" in loaded_dict:
            self.discriminator.load_state_dict(loaded_dict["discriminator_state_dict"], strict=strict)
            self.disc_optimizer.load_state_dict(loaded_dict["disc_optimizer_state_dict"])
        return out


def amp_algorithm_cfg(alg, expert_file: Path, state_dim: int, samples: int) -> dict:
    """What rsl-rl's train config's "algorithm" entry gets for an AMPSpec `alg` (class and amp_cfg); the policy
    replay holds at most the samples of the whole run."""
    return {"class_name": AMPPPO, "amp_cfg": {
        "state_dim": state_dim, "expert_file": str(expert_file), "hidden": list(alg.discriminator_hidden),
        "disc_coef": alg.disc_coef, "grad_penalty": alg.grad_penalty, "amp_reward_coef": alg.amp_reward_coef,
        "task_reward_lerp": alg.task_reward_lerp, "replay_size": min(alg.replay_size, samples),
        "weight_decay": list(alg.disc_weight_decay)}}


# ---------------------------------------------------------------- reference motions (the motion_dataset job)


def cpg_reference_clips(commands: np.ndarray, phase0_s: np.ndarray, *, frames: int, frame_dt_s: float,
                        period_s: float, step_height_m: float, stance_z_m: float,
                        base_height_m: float) -> dict[str, np.ndarray]:
    """Trot clips from the nominal CPG and the leg IK (docs/facts.md#amp, the project's references): clip i
    trots at command (vx, vy, yaw rate) commands[i] from gait clock phase0_s[i]; one frame every frame_dt_s.
    Feet are the CPG targets in the base frame (level base at base_height_m), joints their IK, joint velocities
    central finite differences, base velocities the command, height the nominal one. Returns the AMP states
    (K, frames, 43) in spaces.amp_state_layout order and the parts they are made of."""
    commands = np.asarray(commands, dtype=np.float64)
    k = commands.shape[0]
    t = phase0_s[:, None] + frame_dt_s * np.arange(frames)[None, :]  # (K, T)
    phi = gait_phase(t.reshape(-1), period_s)
    cmd = np.repeat(commands, frames, axis=0)
    feet_fp, _, _ = nominal_foot_targets(phi, cmd, period_s=period_s, step_height_m=step_height_m,
                                         stance_z_m=stance_z_m, neutral_xy=NEUTRAL_FOOT_XY)
    h = np.full(k * frames, base_height_m)
    q = joint_targets_from_feet(footprint_to_base(feet_fp, h)).reshape(k, frames, -1)
    dq = np.gradient(q, frame_dt_s, axis=1)
    feet = foot_positions_base(q.reshape(k * frames, -1)).reshape(k, frames, -1)
    lin = np.zeros((k, frames, 3))
    lin[..., :2] = commands[:, None, :2]
    ang = np.zeros((k, frames, 3))
    ang[..., 2] = commands[:, None, 2]
    z = np.full((k, frames, 1), base_height_m)
    states = np.concatenate([q, feet, lin, ang, dq, z], axis=2)
    return {"states": states.astype(np.float32), "joint_pos": q, "foot_pos_base": feet,
            "foot_targets_footprint": feet_fp.reshape(k, frames, 4, 3), "commands": commands, "phase0_s": phase0_s}


def trot_clips(gait, robot, frame_dt_s: float, clips: int, clip_s: float, zero_command_prob: float,
               seed: int) -> dict[str, np.ndarray]:
    """The motion_dataset job's clips (MotionDatasetStage's [choice]): `clips` trot clips of `clip_s` seconds,
    commands uniform over the gait's ranges (zero with probability zero_command_prob), clock phases uniform over a
    period, one frame every frame_dt_s; cpg_reference_clips's output."""
    rng = np.random.default_rng(seed)
    commands = rng.uniform(np.array(gait.command_lows()), np.array(gait.command_highs()), size=(clips, 3))
    commands[rng.random(clips) < zero_command_prob] = 0.0
    phase0 = rng.uniform(0.0, gait.period_s, size=clips)
    frames = max(2, int(round(clip_s / frame_dt_s)) + 1)
    return cpg_reference_clips(commands, phase0, frames=frames, frame_dt_s=frame_dt_s, period_s=gait.period_s,
                               step_height_m=gait.step_height_m, stance_z_m=robot.foot_radius_m,
                               base_height_m=robot.nominal_base_height_m)


def write_motions(path: Path, clips: dict[str, np.ndarray], frame_dt_s: float, feature_names: list[str]) -> None:
    """The clips as an .npz of plain arrays (no pickles), written atomically."""
    buf = io.BytesIO()
    np.savez(buf, states=clips["states"], commands=clips["commands"], phase0_s=clips["phase0_s"],
             frame_dt_s=np.float64(frame_dt_s), feature_names=np.asarray(feature_names))
    atomic_write_bytes(path, buf.getvalue())


def load_motions(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def load_expert_transitions(path: Path, state_dim: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Every (frame k, frame k+1) pair within each clip, as float32 (M, state_dim) tensors (s, s')."""
    states = load_motions(path)["states"]
    if states.ndim != 3 or states.shape[2] != state_dim or states.shape[1] < 2:
        raise ValueError(f"{path}: expected clips of shape (K, T >= 2, {state_dim}), got {states.shape}")
    s = torch.from_numpy(np.ascontiguousarray(states[:, :-1].reshape(-1, state_dim)))
    s_next = torch.from_numpy(np.ascontiguousarray(states[:, 1:].reshape(-1, state_dim)))
    return s.float(), s_next.float()
