"""MLflow tracking: the embedded sqlite store, parent/child runs, batched metrics, rsl-rl's LogWriter."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Any, Iterable

from rsl_rl.utils.log_writer import LogWriter

MAX_PARAM_LEN = 6000  # MLflow 3 param value limit is 6000 characters


def default_tracking_uri(artifacts: Path) -> str:
    return f"sqlite:///{Path(artifacts).resolve() / 'mlflow.db'}"


def artifact_location(artifacts: Path) -> str:
    return str((Path(artifacts).resolve() / "mlruns").as_uri())


def git_commit(default: str = "unknown") -> str:
    try:
        root = Path(__file__).resolve().parents[1]  # hilma/tracking.py -> the checkout
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        if out.returncode != 0:
            return default
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return out.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return default


def _quiet_mlflow() -> None:
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    import logging

    for name in ("mlflow", "alembic", "sqlalchemy"):
        logging.getLogger(name).setLevel(logging.WARNING)


def client(tracking_uri: str):
    _quiet_mlflow()
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=tracking_uri)


def experiment_id(tracking_uri: str, name: str, artifacts: Path) -> str:
    c = client(tracking_uri)
    exp = c.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    try:
        return c.create_experiment(name, artifact_location=artifact_location(artifacts))
    except Exception:  # created concurrently by another process
        return c.get_experiment_by_name(name).experiment_id


def flatten(d: Any, prefix: str = "") -> dict[str, str]:
    """Flatten a nested spec dict into MLflow params: `stages.0.budget.num_envs` -> '256'."""
    out: dict[str, str] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(d, (list, tuple)) and d and any(isinstance(x, (dict, list, tuple)) for x in d):
        for i, v in enumerate(d):
            out.update(flatten(v, f"{prefix}.{i}"))
    else:
        out[prefix] = str(d)[:MAX_PARAM_LEN]
    return out


class Run:
    """One MLflow run with buffered metrics (log_batch: one log_metric costs ~4 ms, docs/measured.md#services)."""

    def __init__(self, tracking_uri: str, run_id: str):
        from mlflow.entities import Metric, Param, RunTag

        self._Metric, self._Param, self._RunTag = Metric, Param, RunTag
        self.tracking_uri = tracking_uri
        self.run_id = run_id
        self.client = client(tracking_uri)
        self._metrics: list = []

    @classmethod
    def create(cls, tracking_uri: str, experiment: str, artifacts: Path, name: str,
               tags: dict[str, str], parent_run_id: str | None = None) -> "Run":
        c = client(tracking_uri)
        tags = dict(tags)
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        run = c.create_run(experiment_id(tracking_uri, experiment, artifacts), run_name=name, tags=tags)
        return cls(tracking_uri, run.info.run_id)

    def log_params(self, params: dict[str, str]) -> None:
        items = [self._Param(k, v) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self.client.log_batch(self.run_id, params=items[i : i + 100])

    def set_tags(self, tags: dict[str, str]) -> None:
        self.client.log_batch(self.run_id, tags=[self._RunTag(k, str(v)) for k, v in tags.items()])

    def metric(self, key: str, value: float, step: int) -> None:
        key = key.lstrip("/").replace(" ", "_")  # MLflow refuses names starting with "/"
        self._metrics.append(self._Metric(key, float(value), int(time.time() * 1000), int(step)))
        if len(self._metrics) >= 500:
            self.flush()

    def metrics(self, values: dict[str, float], step: int) -> None:
        for k, v in values.items():
            self.metric(k, v, step)

    def flush(self) -> None:
        while self._metrics:
            batch, self._metrics = self._metrics[:1000], self._metrics[1000:]
            self.client.log_batch(self.run_id, metrics=batch)

    def artifact(self, path: Path | str, subdir: str | None = None) -> None:
        path = Path(path)
        if path.is_dir():
            self.client.log_artifacts(self.run_id, str(path), subdir)
        elif path.exists():
            self.client.log_artifact(self.run_id, str(path), subdir)

    def end(self, status: str = "FINISHED") -> None:
        self.flush()
        self.client.set_terminated(self.run_id, status)


class MlflowLogWriter(LogWriter):
    """rsl-rl-lib LogWriter that sends scalars to an MLflow run (no tensorboard)."""

    def __init__(self, log_dir: str | None = None, tracking_uri: str = "", run_id: str = "", **_: Any):
        self.log_dir = log_dir
        self.run = Run(tracking_uri, run_id) if run_id else None
        self.last: dict[str, float] = {}

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        value = float(scalar_value)
        self.last[tag] = value
        if self.run is not None:
            self.run.metric(tag, value, global_step)

    def save_model(self, model_path: str, it: int) -> None:
        if self.run is not None:
            self.run.flush()

    def stop(self) -> None:
        if self.run is not None:
            self.run.flush()


def iter_runs(tracking_uri: str, experiment: str) -> Iterable:
    c = client(tracking_uri)
    exp = c.get_experiment_by_name(experiment)
    if exp is None:
        return []
    return c.search_runs([exp.experiment_id])
