"""StepOStone's CNN + GRU model inside rsl-rl-lib's PPO: it trains on padded trajectories, its memory resets at
episode ends, and its ONNX export with the recurrent state explicit reproduces the model step by step."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils import split_and_pad_trajectories
from tensordict import TensorDict

from hilma.learn.depth_gru import DepthGRUModel
from hilma.learn.export import export_actor

H, W, STATE, ACT = 29, 43, 6, 3


class ImageEnv(VecEnv):
    """A toy vectorised env with a depth image and a state group; episodes of 5 steps; reward favours actions
    equal to the sign of the image's mean brightness seen at the episode's first step (memory pays)."""

    def __init__(self, num_envs: int = 8, seed: int = 0):
        self.num_envs, self.num_actions, self.max_episode_length = num_envs, ACT, 5
        self.device, self.cfg = "cpu", {}
        self.gen = torch.Generator().manual_seed(seed)
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.cue = torch.zeros(num_envs)
        self._new(torch.ones(num_envs, dtype=torch.bool))

    def _new(self, which):
        self.cue[which] = torch.randint(0, 2, (int(which.sum()),), generator=self.gen).float() * 2 - 1
        self.episode_length_buf[which] = 0

    def get_observations(self) -> TensorDict:
        first = (self.episode_length_buf == 0).float()
        image = (0.5 + 0.4 * (self.cue * first)[:, None, None, None]).expand(-1, 1, H, W).clone()
        state = torch.randn(self.num_envs, STATE, generator=self.gen)
        return TensorDict({"policy": state, "depth": image}, batch_size=[self.num_envs])

    def step(self, actions):
        reward = -((actions - self.cue[:, None]) ** 2).mean(dim=1)
        self.episode_length_buf += 1
        dones = self.episode_length_buf >= self.max_episode_length
        self._new(dones)
        return self.get_observations(), reward, dones.long(), {"time_outs": torch.zeros(self.num_envs)}


def _cfg():
    model = {"class_name": DepthGRUModel, "hidden_dims": [64, 32], "activation": "elu",
             "obs_normalization": False}
    return {
        "num_steps_per_env": 10, "save_interval": 1000, "obs_groups": {"actor": ["policy", "depth"],
                                                                       "critic": ["policy", "depth"]},
        "actor": {**model, "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0,
                                                 "std_type": "scalar"}},
        "critic": dict(model),
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 2, "num_mini_batches": 2, "learning_rate": 1e-3},
        "run_name": "", "multi_gpu": None,
    }


@pytest.fixture
def runner(tmp_path):
    torch.manual_seed(0)
    cfg = _cfg()
    return OnPolicyRunner(ImageEnv(), cfg, log_dir=None, device="cpu")


def test_ppo_trains_the_recurrent_depth_model(runner):
    actor = runner.alg.actor
    assert isinstance(actor, DepthGRUModel) and actor.is_recurrent and actor.image_group == "depth"
    before = copy.deepcopy(actor.state_dict())
    runner.learn(2)
    after = actor.state_dict()
    for key in ("encoder.0.weight", "rnn.rnn.weight_hh_l0", "mlp.0.weight"):
        assert not torch.equal(before[key], after[key]), key  # gradients reach the conv, the GRU and the head
        assert torch.isfinite(after[key]).all()


def test_memory_resets_at_episode_ends():
    env = ImageEnv(num_envs=4)
    obs = env.get_observations()
    model = DepthGRUModel(obs, {"actor": ["policy", "depth"]}, "actor", ACT)
    model(obs)
    h = model.get_hidden_state()
    assert h.shape == (1, 4, 64) and h.abs().sum() > 0
    model.reset(torch.tensor([1, 0, 0, 1]))
    h = model.get_hidden_state()
    assert torch.all(h[:, [0, 3]] == 0) and torch.all(h[:, [1, 2]].abs().sum(-1) > 0)



def test_the_update_on_padded_trajectories_sees_what_acting_saw():
    """The update encodes only the valid steps of rsl-rl's padded trajectories: its latents equal those of acting
    step by step with the memory reset at each done, and the padding gives no gradient."""
    torch.manual_seed(1)
    T, N = 7, 3
    obs = TensorDict({"policy": torch.randn(T, N, STATE), "depth": torch.rand(T, N, 1, H, W)}, batch_size=[T, N])
    dones = torch.zeros(T, N, 1)
    dones[2, 0] = dones[4, 1] = dones[0, 2] = dones[5, 2] = 1.0  # trajectories of 3, 4 / 5, 2 / 1, 5, 1 steps
    model = DepthGRUModel(obs[0], {"actor": ["policy", "depth"]}, "actor", ACT)
    acted = []
    for t in range(T):
        acted.append(model.get_latent(obs[t]).detach())
        model.reset(dones[t, :, 0])
    padded, masks = split_and_pad_trajectories(obs, dones)
    assert masks.sum() == T * N and masks.numel() > T * N  # there is padding
    padded["depth"][~masks] = float("nan")  # what the padding holds must not matter
    latent = model.get_latent(padded, masks, torch.zeros(1, masks.shape[1], model.gru_hidden_dim))
    torch.testing.assert_close(latent, torch.stack(acted), atol=1e-5, rtol=1e-5)
    latent.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.encoder.parameters())

def test_one_image_group_is_required():
    obs = TensorDict({"policy": torch.zeros(2, STATE)}, batch_size=[2])
    with pytest.raises(ValueError, match="exactly one"):
        DepthGRUModel(obs, {"actor": ["policy"]}, "actor", ACT)


def test_onnx_export_carries_the_recurrent_state(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    env = ImageEnv(num_envs=1, seed=3)
    torch.manual_seed(1)
    model = DepthGRUModel(env.get_observations(), {"actor": ["policy", "depth"]}, "actor", ACT).eval()
    files = export_actor(model, tmp_path, {"recurrent": True})
    session = ort.InferenceSession(str(tmp_path / files["onnx"]))
    scripted = torch.jit.load(str(tmp_path / files["torchscript"]))
    h = np.zeros((1, 1, 64), dtype=np.float32)
    h_jit = torch.zeros(1, 1, 64)
    model.reset()
    for _ in range(3):  # the model's own hidden state and the exported ones evolve together
        obs = env.get_observations()
        with torch.no_grad():
            expected = model(obs).numpy()
            jit_actions, h_jit = scripted(obs["policy"], obs["depth"], h_jit)
        actions, h = session.run(None, {"obs": obs["policy"].numpy(), "depth": obs["depth"].numpy(), "h_in": h})
        np.testing.assert_allclose(actions, expected, atol=1e-5)
        np.testing.assert_allclose(jit_actions.numpy(), expected, atol=1e-5)
        env.step(torch.zeros(1, ACT))
