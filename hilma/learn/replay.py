"""Replay buffer: a ring of preallocated tensors with uniform sampling and a weights_only-safe state_dict."""

from __future__ import annotations

import torch

FIELDS = ("obs", "action", "reward", "next_obs", "terminated")


class ReplayBuffer:
    """Transitions (obs, action, reward, next_obs, terminated) in a ring of `capacity` rows.

    `terminated` is true termination only (1.0 = no bootstrap); a time-out is not a termination.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity, self.obs_dim, self.act_dim = int(capacity), int(obs_dim), int(act_dim)
        self.obs = torch.zeros(capacity, obs_dim)
        self.action = torch.zeros(capacity, act_dim)
        self.reward = torch.zeros(capacity)
        self.next_obs = torch.zeros(capacity, obs_dim)
        self.terminated = torch.zeros(capacity)
        self.ptr = 0  # next row to write
        self.size = 0  # rows filled

    def __len__(self) -> int:
        return self.size

    def add(self, obs, act, rew, next_obs, terminated) -> None:
        """Append one transition (obs of shape (obs_dim,)) or a batch (leading dim N); overwrites the oldest."""
        obs = torch.as_tensor(obs, dtype=torch.float32).reshape(-1, self.obs_dim)
        n = obs.shape[0]
        values = (obs, torch.as_tensor(act, dtype=torch.float32).reshape(n, self.act_dim),
                  torch.as_tensor(rew, dtype=torch.float32).reshape(n),
                  torch.as_tensor(next_obs, dtype=torch.float32).reshape(n, self.obs_dim),
                  torch.as_tensor(terminated, dtype=torch.float32).reshape(n))
        if n > self.capacity:  # only the newest `capacity` rows would survive anyway
            values = tuple(v[-self.capacity:] for v in values)
            self.ptr = (self.ptr + n - self.capacity) % self.capacity
            n = self.capacity
        rows = (self.ptr + torch.arange(n)) % self.capacity
        for name, v in zip(FIELDS, values):
            getattr(self, name)[rows] = v
        self.ptr = (self.ptr + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """n transitions drawn uniformly with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = torch.randint(0, self.size, (n,), generator=generator)
        return {name: getattr(self, name).index_select(0, idx) for name in FIELDS}

    def state_dict(self) -> dict:
        """Only the filled rows plus pointer/size (tensors and ints: loads with torch.load(weights_only=True))."""
        state = {name: getattr(self, name)[: self.size].clone() for name in FIELDS}
        state.update(ptr=self.ptr, size=self.size, capacity=self.capacity)
        return state

    @staticmethod
    def state_problem(state) -> str | None:
        """What makes `state` not a state_dict of a ReplayBuffer (a file that loads but is something else, or
        was cut), or None."""
        if not isinstance(state, dict):
            return f"a {type(state).__name__}, not a replay buffer"
        missing = [k for k in (*FIELDS, "ptr", "size", "capacity") if k not in state]
        if missing:
            return f"no {', '.join(missing)}"
        if not all(isinstance(state[k], torch.Tensor) for k in FIELDS):
            return "its transitions are not tensors"
        size, capacity = int(state["size"]), int(state["capacity"])
        if not 0 <= size <= capacity or not 0 <= int(state["ptr"]) < max(capacity, 1):
            return f"size {size}, ptr {int(state['ptr'])} and capacity {capacity} do not fit together"
        obs, act = state["obs"], state["action"]
        if obs.ndim != 2 or act.ndim != 2 or state["next_obs"].shape != obs.shape:
            return "its observations or actions are not (rows, dim) tables"
        if any(state[k].shape[0] != size for k in FIELDS):
            return f"its tables do not all have its {size} rows"
        return None

    def load_state_dict(self, state: dict) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} != {self.capacity}")
        size = int(state["size"])
        for name in FIELDS:
            getattr(self, name)[:size] = state[name]
        self.ptr, self.size = int(state["ptr"]), size
