"""MLflow tracking: the embedded sqlite store, parent/child runs, batched metrics, rsl-rl's LogWriter."""

from __future__ import annotations

import contextlib
import os
import subprocess
import time
from pathlib import Path
from typing import Any, Iterable

from rsl_rl.utils.log_writer import LogWriter

MAX_PARAM_LEN = 6000  # MLflow 3 param value limit is 6000 characters
# Buffered metrics go out at 500 or after this many seconds: the UI's curves are at most this stale, and a
# killed job loses at most this much of the log past its checkpoint (which its resumed run computes again).
FLUSH_EVERY_S = float(os.environ.get("HILMA_MLFLOW_FLUSH_S", "10"))
# rsl-rl logs `<key>/time` at step = int(seconds trained), every other key at step = iteration.
TIME_AXIS_SUFFIX = "/time"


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


_READY_STORES: set[str] = set()  # sqlite stores this process has opened (their tables exist)


@contextlib.contextmanager
def _sqlite_init_lock(tracking_uri: str):
    """Two processes opening a new sqlite store at once both run its migrations and one fails (alembic: "expected
    to match one row when updating ..."): the first opening in each process holds an exclusive lock on a file
    beside the database (a local lock, as sqlite itself needs a local disk), released at exit or death."""
    import fcntl

    db = Path(tracking_uri[len("sqlite:///"):])
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".init-lock"), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def client(tracking_uri: str):
    _quiet_mlflow()
    from mlflow.tracking import MlflowClient

    if tracking_uri in _READY_STORES or not tracking_uri.startswith("sqlite:///"):
        return MlflowClient(tracking_uri=tracking_uri)
    with _sqlite_init_lock(tracking_uri):
        c = MlflowClient(tracking_uri=tracking_uri)
        c._tracking_client.store  # creates the tables where there are none
    _READY_STORES.add(tracking_uri)
    return c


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


# Reopened runs whose killed attempt's metrics past the resumed checkpoint are still to be deleted: run id ->
# (last step kept, last time-axis step kept); None: keep nothing. Shared by every Run object of a run in this
# process (rsl-rl's writer opens its own), and applied before the first new metric is written.
_PENDING_TRUNCATION: dict[str, tuple[int | None, float | None]] = {}


class Run:
    """One MLflow run with buffered metrics (log_batch: one log_metric costs ~4 ms, docs/measured.md#services)."""

    def __init__(self, tracking_uri: str, run_id: str):
        from mlflow.entities import Metric, Param, RunTag

        self._Metric, self._Param, self._RunTag = Metric, Param, RunTag
        self.tracking_uri = tracking_uri
        self.run_id = run_id
        self.client = client(tracking_uri)
        self._metrics: list = []
        self._flushed_at = time.time()
        self.reopened = False

    @classmethod
    def reopen(cls, tracking_uri: str, run_id: str, parent_run_id: str | None = None) -> "Run | None":
        """The run of a job resumed after a kill, RUNNING again (under `parent_run_id`, the earlier parent kept in
        a tag); None if the store has no such live run. Until `resumed_at` says where the job resumes, every
        metric the killed attempt logged counts as not kept (deleted before the first new one is written)."""
        from mlflow.exceptions import MlflowException

        c = client(tracking_uri)
        try:
            info = c.get_run(run_id)
        except MlflowException:
            return None
        if info.info.lifecycle_stage != "active":
            return None
        c.update_run(run_id, "RUNNING")
        run = cls(tracking_uri, run_id)
        run.reopened = True
        tags = {"hilma.resumed": str(int(info.data.tags.get("hilma.resumed", "0")) + 1)}
        old_parent = info.data.tags.get("mlflow.parentRunId")
        if parent_run_id and old_parent and old_parent != parent_run_id:
            earlier = [p for p in info.data.tags.get("hilma.earlier_parent_run_ids", "").split(",") if p]
            tags.update({"mlflow.parentRunId": parent_run_id,
                         "hilma.earlier_parent_run_ids": ",".join([*earlier, old_parent])})
        run.set_tags(tags)
        _PENDING_TRUNCATION[run_id] = (None, None)
        return run

    def resumed_at(self, step: int | None, time_s: float | None = None) -> None:
        """The job resumed from a checkpoint holding everything logged up to `step` (None: from scratch) and, on
        rsl-rl's time axis, up to `time_s` seconds trained: what a killed attempt logged past them goes."""
        if self.reopened:
            _PENDING_TRUNCATION[self.run_id] = (step, time_s)
            self._truncate()

    def _truncate(self) -> None:
        pending = _PENDING_TRUNCATION.pop(self.run_id, None)
        if pending is None:
            return
        step, time_s = pending
        deleted = delete_metrics_after(self.tracking_uri, self.run_id, step, time_s)
        if deleted is None:
            where = "from the start" if step is None else f"past step {step}"
            self.set_tags({"hilma.metrics_overlap_after_step": "-1" if step is None else str(step)})
            print(f"[tracking] {self.tracking_uri.split(':')[0]} store: metric points cannot be deleted, so run "
                  f"{self.run_id} keeps the killed attempt's values {where} beside the resumed ones", flush=True)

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
        if len(self._metrics) >= 500 or time.time() - self._flushed_at >= FLUSH_EVERY_S:
            self.flush()

    def metrics(self, values: dict[str, float], step: int) -> None:
        for k, v in values.items():
            self.metric(k, v, step)

    def flush(self) -> None:
        self._flushed_at = time.time()
        if self._metrics and self.run_id in _PENDING_TRUNCATION:
            self._truncate()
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
        if status == "FINISHED":
            self._truncate()  # a reopened run that completed without logging keeps nothing of its killed attempt
        else:  # failed before it said where it resumed: the next attempt decides
            _PENDING_TRUNCATION.pop(self.run_id, None)
        self.client.set_terminated(self.run_id, status)


def delete_metrics_after(tracking_uri: str, run_id: str, step: int | None, time_s: float | None = None) -> int | None:
    """Delete a run's metric points past a checkpoint: step > `step` (every point if None); for keys on rsl-rl's
    time axis (`*/time`) step > `time_s` (every point if None). The number deleted; None where the store cannot.

    MLflow has no API to delete metric points (mlflow/mlflow#2973, open): for a SQL store (sqlite, the default,
    or a database) this deletes the rows of its `metrics` table in the store's own SQLAlchemy session and
    recomputes the run's `latest_metrics` rows of the keys touched (the values search and the run page show),
    in one transaction. Other stores (a tracking server over REST, a file store) cannot: None."""
    from sqlalchemy import and_, or_, true

    from mlflow.store.tracking.dbmodels.models import SqlLatestMetric, SqlMetric
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    store = client(tracking_uri)._tracking_client.store
    if not isinstance(store, SqlAlchemyStore):
        return None
    on_time_axis = SqlMetric.key.endswith(TIME_AXIS_SUFFIX)
    past = or_(and_(~on_time_axis, SqlMetric.step > step if step is not None else true()),
               and_(on_time_axis, SqlMetric.step > int(time_s) if time_s is not None else true()))
    with store.ManagedSessionMaker(read_only=False) as session:
        rows = session.query(SqlMetric).filter(SqlMetric.run_uuid == run_id, past)
        keys = sorted({k for (k,) in rows.with_entities(SqlMetric.key).distinct()})
        if not keys:
            return 0
        deleted = rows.delete(synchronize_session=False)
        session.query(SqlLatestMetric).filter(SqlLatestMetric.run_uuid == run_id,
                                              SqlLatestMetric.key.in_(keys)).delete(synchronize_session=False)
        for key in keys:
            last = (session.query(SqlMetric).filter(SqlMetric.run_uuid == run_id, SqlMetric.key == key)
                    .order_by(SqlMetric.step.desc(), SqlMetric.timestamp.desc(), SqlMetric.value.desc()).first())
            if last is not None:
                session.add(SqlLatestMetric(run_uuid=run_id, key=key, value=last.value, timestamp=last.timestamp,
                                            step=last.step, is_nan=last.is_nan))
    return deleted


class MlflowLogWriter(LogWriter):
    """rsl-rl-lib LogWriter that sends scalars to an MLflow run (no tensorboard)."""

    def __init__(self, log_dir: str | None = None, tracking_uri: str = "", run_id: str = "",
                 time_offset_s: float = 0.0, **_: Any):
        self.log_dir = log_dir
        self.run = Run(tracking_uri, run_id) if run_id else None
        self.last: dict[str, float] = {}
        # rsl-rl counts its time axis from 0 in each process: a resumed job's goes on from the checkpoint's
        self.time_offset_s = float(time_offset_s)

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        value = float(scalar_value)
        self.last[tag] = value
        if self.run is not None:
            if tag.endswith(TIME_AXIS_SUFFIX):
                global_step = int(global_step + self.time_offset_s)
            self.run.metric(tag, value, global_step)

    def flush(self) -> None:
        if self.run is not None:
            self.run.flush()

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


def running_runs(tracking_uri: str) -> list:
    """Every run of the store still marked RUNNING (every experiment)."""
    from mlflow.entities import ViewType

    c = client(tracking_uri)
    ids = [e.experiment_id for e in c.search_experiments(view_type=ViewType.ACTIVE_ONLY)]
    out: list = []
    for i in range(0, len(ids), 100):  # search_runs takes at most 100 experiments
        token = None
        while True:
            page = c.search_runs(ids[i : i + 100], "attributes.status = 'RUNNING'", max_results=1000,
                                 page_token=token)
            out += list(page)
            token = page.token
            if not token:
                break
    return out


def mark_killed(tracking_uri: str, run_id: str, why: str) -> None:
    c = client(tracking_uri)
    c.set_tag(run_id, "hilma.killed_because", why)
    c.set_terminated(run_id, "KILLED")
