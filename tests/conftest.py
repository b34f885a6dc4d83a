"""Shared test helpers: run the real `hilma` CLI in a subprocess, project paths."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"


def hilma(*args: str, cwd: Path | None = None, timeout: float = 600, env: dict | None = None):
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "hilma", *map(str, args)], cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=timeout, env=full_env)


@pytest.fixture
def write(tmp_path):
    """Write a YAML file into the test's temp dir and return its path."""

    def _write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        return path

    return _write


def others_unshifted_by_restarts(make_env, step, steps: int, restart_at: tuple[int, ...]) -> bool:
    """Whether envs 0 and 2 of a 3-env batch step exactly alike when env 1 restarts after each step in `restart_at`
    and when env 1 is instead held from the first of them. `step(env)` steps the env and returns what is compared
    (of envs 0 and 2). An evaluation protocol's envs must (their random streams are their own); training's shared
    stream does not."""
    import numpy as np

    seen = {}
    for variant in ("restarts", "held"):
        env = make_env()
        rows = []
        for k in range(steps):
            rows.append(step(env))
            if variant == "restarts" and k in restart_at:
                env.ctrl.reset_envs(np.array([1]))
                env._start(np.array([1]))
            if variant == "held" and k == restart_at[0]:
                env.ctrl.sim.hold(1)
        seen[variant] = np.stack(rows)
        env.close()
    return np.array_equal(seen["restarts"], seen["held"])
