"""Off-policy networks: a batched Q ensemble (all heads in one module) and a tanh-Gaussian actor."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

ACTIVATIONS = {"relu": F.relu, "tanh": torch.tanh, "elu": F.elu, "selu": F.selu, "gelu": F.gelu}


def dropout_mask(shape: torch.Size, p: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """Inverted-dropout mask: 0 with probability p, else 1/(1-p), i.i.d. per element.

    Drawing one uniform per unit is what dominated a CPU DroQ update (the RNG, not the matmuls). The
    dropped units of an i.i.d. Bernoulli(p) sequence are separated by Geometric(p) gaps, so we draw
    ~n*p gaps (1,300 instead of 131,000 numbers for 2x256x256 at p = 0.01) and cumsum them into positions.
    """
    n = math.prod(shape)
    draw = int(n * p + 6 * math.sqrt(n * p) + 16)  # enough gaps to pass n almost always; top up otherwise
    pos = torch.empty(draw, dtype=torch.float64).geometric_(p, generator=generator).cumsum_(0)
    while pos[-1] <= n:
        more = torch.empty(draw, dtype=torch.float64).geometric_(p, generator=generator).cumsum_(0)
        pos = torch.cat([pos, more.add_(pos[-1])])
    drop = pos[pos <= n].long().sub_(1)  # gap sums are 1-based positions
    return torch.full((n,), 1.0 / (1.0 - p)).index_fill_(0, drop, 0.0).view(shape)


class QEnsemble(nn.Module):
    """`num_qs` independent Q(s, a) MLPs evaluated together with batched matmuls.

    Layer i holds weight (num_qs, in, out) and bias (num_qs, 1, out); each hidden layer is
    Linear -> Dropout -> LayerNorm -> ReLU (DroQ / WITP order). Returns Q values of shape (num_qs, B).

    Dropout draws from `generator` when one is given, so the owner (DroQ) controls all randomness;
    it is active in training mode only (DroQ keeps the critic and its target in training mode).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 128), num_qs: int = 2,
                 dropout: float = 0.01, layer_norm: bool = True):
        super().__init__()
        if not 0.0 <= dropout < 1.0:
            raise ValueError("dropout must be in [0, 1)")
        self.num_qs, self.dropout, self.layer_norm = num_qs, float(dropout), layer_norm
        sizes = (obs_dim + act_dim, *hidden, 1)
        self.weights = nn.ParameterList(nn.Parameter(torch.empty(num_qs, i, o)) for i, o in zip(sizes, sizes[1:]))
        self.biases = nn.ParameterList(nn.Parameter(torch.empty(num_qs, 1, o)) for o in sizes[1:])
        # Per-head LayerNorm affine (gain 1, shift 0), one pair per hidden layer.
        self.ln_gains = nn.ParameterList(nn.Parameter(torch.ones(num_qs, 1, h)) for h in hidden) if layer_norm else None
        self.ln_shifts = nn.ParameterList(nn.Parameter(torch.zeros(num_qs, 1, h)) for h in hidden) if layer_norm else None
        self.reset_parameters()

    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """nn.Linear's default init, drawn independently for every head: U(-1/sqrt(fan_in), 1/sqrt(fan_in))."""
        for w, b in zip(self.weights, self.biases):
            bound = 1.0 / math.sqrt(w.shape[1])
            nn.init.uniform_(w, -bound, bound, generator=generator)
            nn.init.uniform_(b, -bound, bound, generator=generator)

    def forward(self, obs: torch.Tensor, act: torch.Tensor, heads: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Q values (num_heads, B); `heads` (index tensor) evaluates only that subset of the ensemble."""
        pick = (lambda p: p) if heads is None else (lambda p: p.index_select(0, heads))
        x = torch.cat([obs, act], dim=-1)
        n = self.num_qs if heads is None else len(heads)
        h = x.unsqueeze(0).expand(n, *x.shape)  # (Q, B, in), no copy
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(pick(b), h, pick(w))
            if i == last:
                break
            if self.training and self.dropout > 0:
                h = h * dropout_mask(h.shape, self.dropout, generator)
            if self.layer_norm:
                h = torch.addcmul(pick(self.ln_shifts[i]), F.layer_norm(h, h.shape[-1:]), pick(self.ln_gains[i]))
            h = F.relu(h)
        return h.squeeze(-1)


class TanhGaussianActor(nn.Module):
    """MLP -> (mean, log_std) of a Gaussian squashed by tanh; actions lie in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (128, 64),
                 activations: tuple[str, ...] = ("relu", "tanh"), log_std_min: float = -5.0,
                 log_std_max: float = 2.0):
        super().__init__()
        if len(activations) != len(hidden):
            raise ValueError("one activation per hidden layer")
        sizes = (obs_dim, *hidden)
        self.layers = nn.ModuleList(nn.Linear(i, o) for i, o in zip(sizes, sizes[1:]))
        self.acts = [ACTIVATIONS[a] for a in activations]
        self.head = nn.Linear(sizes[-1], 2 * act_dim)  # mean and log_std in one matmul
        self.log_std_min, self.log_std_max = log_std_min, log_std_max

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = obs
        for layer, act in zip(self.layers, self.acts):
            h = act(layer(h))
        mean, log_std = self.head(h).chunk(2, dim=-1)
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised action in [-1, 1] and its log-prob (B,), with the tanh change of variables."""
        mean, log_std = self(obs)
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        u = mean + log_std.exp() * eps
        # log N(u; mean, std) - log|d tanh(u)/du|, with log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)).
        log_prob = -0.5 * eps.square() - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = log_prob - 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
        return torch.tanh(u), log_prob.sum(-1)

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self(obs)[0])
