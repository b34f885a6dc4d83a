"""StepOStone's recurrent vision network (paper Sec. V-B) as an rsl-rl-lib model: depth -> CNN -> GRU, concatenated
with the state observation, then an MLP head; rsl-rl builds it when its `class_name` is this class."""

from __future__ import annotations

import copy

import torch
import torch.nn as nn
from rsl_rl.models.mlp_model import MLPModel
from rsl_rl.modules import RNN, HiddenState
from rsl_rl.utils import unpad_trajectories
from tensordict import TensorDict



def depth_encoder(channels: int, height: int, width: int, latent_dim: int) -> nn.Sequential:
    """The paper's encoder: conv 5x5 x32, max-pool 2, conv 3x3 x64, ReLU, linear -> latent_dim (no padding)."""
    convs = nn.Sequential(nn.Conv2d(channels, 32, 5), nn.MaxPool2d(2), nn.Conv2d(32, 64, 3), nn.ReLU(), nn.Flatten())
    with torch.no_grad():
        flat = convs(torch.zeros(1, channels, height, width)).shape[-1]
    # [choice] A ReLU after the linear layer too, so the GRU sees the non-negative features a conv stack gives.
    return nn.Sequential(*convs, nn.Linear(flat, latent_dim), nn.ReLU())


class DepthGRUModel(MLPModel):
    """Observation groups of shape (B, C, H, W) are depth images (exactly one), the others (B, D) state. The
    image goes through `depth_encoder` and a GRU of `gru_hidden_dim`; the GRU's output and the (optionally
    normalised) state are the MLP head's input. Recurrent, so rsl-rl's PPO trains it on padded trajectories."""

    is_recurrent: bool = True

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 hidden_dims: tuple[int, ...] | list[int] = (64, 32), activation: str = "elu",
                 obs_normalization: bool = False, distribution_cfg: dict | None = None,
                 depth_latent_dim: int = 64, gru_hidden_dim: int = 64) -> None:
        self.gru_hidden_dim, self.depth_latent_dim = gru_hidden_dim, depth_latent_dim
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation, obs_normalization,
                         distribution_cfg)
        c, h, w = self.image_shape
        # channels_last: oneDNN's convolutions (forward and backward) in that layout took half the time on this
        # CPU (BENCHMARKS.md, "StepOStone planner update").
        self.encoder = depth_encoder(c, h, w, depth_latent_dim).to(memory_format=torch.channels_last)
        self.rnn = RNN(depth_latent_dim, gru_hidden_dim, 1, "gru")

    def _get_obs_dim(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str) -> tuple[list[str], int]:
        images = [g for g in obs_groups[obs_set] if obs[g].dim() == 4]
        state = [g for g in obs_groups[obs_set] if obs[g].dim() == 2]
        if len(images) != 1 or len(images) + len(state) != len(obs_groups[obs_set]):
            raise ValueError(f"DepthGRUModel: {obs_set} needs exactly one (B, C, H, W) image group and (B, D) state "
                             f"groups, got shapes {[tuple(obs[g].shape) for g in obs_groups[obs_set]]}")
        self.image_group = images[0]
        self.image_shape = tuple(obs[self.image_group].shape[1:])
        return state, sum(obs[g].shape[-1] for g in state)

    def _get_latent_dim(self) -> int:
        return self.obs_dim + self.gru_hidden_dim

    def get_latent(self, obs: TensorDict, masks: torch.Tensor | None = None,
                   hidden_state: HiddenState = None) -> torch.Tensor:
        image = obs[self.image_group]
        if masks is None:  # acting: (B, C, H, W)
            features = self.encoder(image.reshape(-1, *image.shape[-3:])).reshape(*image.shape[:-3], -1)
        else:  # the update: (T, B, C, H, W) padded trajectories. Only the valid steps are encoded; the padding's
            # features stay zero, and the GRU reads them only after a trajectory's last valid step.
            features = image.new_zeros(*masks.shape, self.depth_latent_dim)
            features[masks] = self.encoder(image[masks])
        memory = self.rnn(features, masks, hidden_state)
        if masks is None:
            memory = memory.squeeze(0)
        state = super().get_latent(obs)
        if masks is not None:
            state = unpad_trajectories(state, masks)
        return torch.cat([state, memory], dim=-1)

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        self.rnn.reset(dones, hidden_state)

    def get_hidden_state(self) -> HiddenState:
        return self.rnn.hidden_state  # type: ignore[return-value]

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        self.rnn.detach_hidden_state(dones)

    def as_onnx(self, verbose: bool = False) -> nn.Module:
        return DepthGRUExport(self)

    def as_jit(self) -> nn.Module:
        return DepthGRUExport(self)


class DepthGRUExport(nn.Module):
    """The deterministic policy with its recurrent state explicit: (state, depth, h_in) -> (actions, h_out);
    h is (1, B, gru_hidden_dim), zeros at an episode's start. The contract for ONNX and TorchScript alike."""

    def __init__(self, model: DepthGRUModel) -> None:
        super().__init__()
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.encoder = copy.deepcopy(model.encoder)
        self.gru = copy.deepcopy(model.rnn.rnn)
        self.mlp = copy.deepcopy(model.mlp)
        self.deterministic_output = (model.distribution.as_deterministic_output_module()
                                     if model.distribution is not None else nn.Identity())
        self.state_dim, self.image_shape, self.hidden_dim = model.obs_dim, model.image_shape, model.gru_hidden_dim
        self.image_group = model.image_group

    def forward(self, state: torch.Tensor, image: torch.Tensor,
                h_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        memory, h_out = self.gru(self.encoder(image).unsqueeze(0), h_in)
        latent = torch.cat([self.obs_normalizer(state), memory.squeeze(0)], dim=-1)
        return self.deterministic_output(self.mlp(latent)), h_out

    def get_dummy_inputs(self) -> tuple[torch.Tensor, ...]:
        return (torch.zeros(1, self.state_dim), torch.zeros(1, *self.image_shape), torch.zeros(1, 1, self.hidden_dim))

    @property
    def input_names(self) -> list[str]:
        return ["obs", self.image_group, "h_in"]

    @property
    def output_names(self) -> list[str]:
        return ["actions", "h_out"]
