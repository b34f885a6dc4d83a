"""A planner env in a child process: its physics runs on one core while the learner updates on the other.

`step_async(actions)` hands the actions over and returns at once; `step_wait()` returns what `env.step` returned.
The learner calls its update between the two, so env stepping and gradient steps overlap (see
`hilma.run.jobs.navload.run_planner_job`). Nothing in the child depends on timing, so results stay
deterministic under a seed.
"""

from __future__ import annotations

import io
import multiprocessing as mp
import traceback
from typing import Any, Callable

import numpy as np


def _state_bytes(state) -> bytes:
    """An env state as torch.save bytes: tensors cross the pipe as plain bytes, not as shared-memory handles."""
    import torch

    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()


def _bytes_state(data: bytes):
    import torch

    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)


def _worker(conn, make_env: Callable[..., Any], kwargs: dict) -> None:
    import torch

    torch.set_num_threads(1)  # the learner owns the other core
    try:
        env = make_env(**kwargs)
        conn.send(("ready", {"obs_dim": env.obs_dim, "act_dim": env.act_dim, "num_envs": env.num_envs}))
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":
                conn.send(("ok", env.step(arg)))
            elif cmd == "reset":
                conn.send(("ok", env.reset()))
            elif cmd == "get_state":
                conn.send(("ok", _state_bytes(env.state_dict())))
            elif cmd == "set_state":
                try:
                    env.load_state_dict(_bytes_state(arg))
                except (ValueError, KeyError) as exc:  # a state that does not fit: the env goes on as it was
                    conn.send(("unfit", f"{type(exc).__name__}: {exc}"))
                else:
                    conn.send(("ok", None))
            elif cmd == "close":
                env.close()
                conn.send(("ok", None))
                return
    except (EOFError, KeyboardInterrupt):
        return
    except BaseException as exc:  # the parent re-raises it with the child's traceback
        conn.send(("error", (type(exc).__name__, str(exc), traceback.format_exc())))


class EnvWorkerError(RuntimeError):
    """The env child process failed (its traceback is in the message) or died."""


class SubprocEnv:
    """`make_env(**kwargs)` built and stepped in a spawned child; `make_env` must be a top-level function."""

    def __init__(self, make_env: Callable[..., Any], **kwargs):
        ctx = mp.get_context("spawn")  # never fork a process that holds Ray and torch threads
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker, args=(child, make_env, kwargs), daemon=True, name="hilma-env")
        self._proc.start()
        child.close()
        self._pending = False
        info = self._recv()
        self.obs_dim, self.act_dim, self.num_envs = info["obs_dim"], info["act_dim"], info["num_envs"]

    def _send(self, msg) -> None:
        try:
            self._conn.send(msg)
        except (BrokenPipeError, ConnectionError, OSError):
            raise EnvWorkerError(f"the env worker process died (exit code {self._proc.exitcode})") from None

    def _recv(self):
        try:
            status, value = self._conn.recv()
        except (EOFError, ConnectionError, OSError):
            raise EnvWorkerError(f"the env worker process died (exit code {self._proc.exitcode})") from None
        if status == "unfit":
            raise ValueError(value)
        if status == "error":
            name, msg, tb = value
            raise EnvWorkerError(f"env worker: {name}: {msg}\n{tb}")
        return value

    def reset(self) -> np.ndarray:
        self._send(("reset", None))
        return self._recv()

    def get_state(self) -> dict:
        """The child env's state_dict() (for a checkpoint; between steps)."""
        self._send(("get_state", None))
        return _bytes_state(self._recv())

    def set_state(self, state: dict) -> None:
        """The child env's load_state_dict(state); a state that does not fit raises ValueError here (and the
        child's env goes on as it was)."""
        self._send(("set_state", _state_bytes(state)))
        self._recv()

    def step_async(self, actions: np.ndarray) -> None:
        self._send(("step", np.asarray(actions)))
        self._pending = True

    def step_wait(self):
        self._pending = False
        return self._recv()

    def step(self, actions: np.ndarray):
        self.step_async(actions)
        return self.step_wait()

    def close(self) -> None:
        if self._proc.is_alive():
            try:
                if self._pending:
                    self._recv()
                self._send(("close", None))
                self._recv()
            except (EnvWorkerError, OSError):
                pass
            self._proc.join(timeout=10)
            if self._proc.is_alive():
                self._proc.kill()
        self._conn.close()

    def __enter__(self) -> "SubprocEnv":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
