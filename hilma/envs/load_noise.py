"""The load position a NavLoad policy observes: a UWB-like tag whose noise grows near the robot (its body blocks the
tag; paper Sec. VI-A3), shared by the planner env and the baselines' env."""

from __future__ import annotations

import numpy as np

PER_ATTEMPT_STREAM = 7921  # the per-attempt generators' seed is (env seed, this, the attempt's episode id)


class LoadTagNoise:
    """Noise on the observed load position, std `near_std_m` within `near_radius_m` of the robot, else `far_std_m`.

    Two ways to draw it:
    - shared (training and collection): one draw per observation from the env's own generator, as the shipped
      policies and data were made;
    - per attempt (the evaluation protocol's fixed starts): each env draws from a generator of its own, seeded by
      its attempt (episode id) at the attempt's start, one draw per step. The other attempts' falls, ends and
      restarts then never shift an attempt's noise, so its outcome does not depend on what runs beside it (an
      evaluation may stop simulating the attempts that ended, hilma.eval.navload.run_protocol).
    """

    def __init__(self, far_std_m: float, near_std_m: float, near_radius_m: float, num_envs: int,
                 shared_rng: np.random.Generator, seed: int, per_attempt: bool):
        self.far_std, self.near_std, self.near_radius = far_std_m, near_std_m, near_radius_m
        self.enabled = far_std_m > 0 or near_std_m > 0
        self.shared_rng, self.seed, self.per_attempt = shared_rng, seed, per_attempt
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._unit = np.zeros((num_envs, 2))  # per attempt: this step's standard normal draw of each env

    def start(self, ids: np.ndarray, episode_ids: np.ndarray) -> None:
        """Attempts `episode_ids` start in envs `ids`: their own streams, and their first draw."""
        if not (self.enabled and self.per_attempt):
            return
        for i, ep in zip(np.atleast_1d(ids), np.atleast_1d(episode_ids)):
            self._rngs[i] = np.random.default_rng([self.seed, PER_ATTEMPT_STREAM, int(ep)])
            self._unit[i] = self._rngs[i].normal(size=2)

    def advance(self) -> None:
        """The state moved on (a step): every env's next draw."""
        if not (self.enabled and self.per_attempt):
            return
        for i, g in enumerate(self._rngs):
            if g is not None:
                self._unit[i] = g.normal(size=2)

    def observe(self, load_xy: np.ndarray, robot_xy: np.ndarray) -> np.ndarray:
        """(N, 2) the observed load positions."""
        if not self.enabled:
            return load_xy
        near = np.linalg.norm(load_xy - robot_xy, axis=1) < self.near_radius
        std = np.where(near, self.near_std, self.far_std)
        unit = self._unit if self.per_attempt else self.shared_rng.normal(size=load_xy.shape)
        return load_xy + unit * std[:, None]
