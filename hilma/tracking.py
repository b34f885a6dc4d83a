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


def is_server(tracking_uri: str) -> bool:
    """An MLflow tracking server (`mlflow server`), reached over HTTP: it keeps the runs and, started with
    `--serve-artifacts`, their artifacts (a client on any node uploads through it)."""
    return tracking_uri.startswith(("http://", "https://"))


def server_problem(tracking_uri: str, timeout_s: float = 5.0) -> str | None:
    """Why an MLflow server does not answer its /health page (None: it does). MLflow's client retries an
    unreachable server for minutes; this says so at once."""
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(tracking_uri.rstrip("/") + "/health", timeout=timeout_s) as r:
            return None if r.status == 200 else f"its /health answered HTTP {r.status}"
    except urllib.error.HTTPError as exc:
        return f"its /health answered HTTP {exc.code}"
    except (OSError, ValueError) as exc:
        return f"cannot reach the MLflow server ({getattr(exc, 'reason', None) or exc})"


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


# The experiment tags hilma sets. MLflow 3's UI shows an experiment as "Machine learning" (runs table first) or
# "GenAI apps & agents" (traces first) by `mlflow.experimentKind` where its sidebar's workflow switch is off; where
# it is on (MLflow 3.18's default) the switch decides, from the URL's `workflowType` or the browser's last choice:
# the URLs hilma prints carry `workflowType=machine_learning` (hilma/ui_links.py).
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"
NOTE_TAG = "mlflow.note.content"  # the description on the experiment's and a run's page (Markdown)
EXPERIMENT_NOTE = """Runs of this experiment (tag `hilma.kind`):

- `experiment`: one per `hilma run` (its resolved spec as params `stages.STAGE....`), parent of the rest;
- `job`: one per training / collect / evaluate job, its curve as metrics (`hilma.cached = true`: a job found
  completed, its artifacts folder in `hilma.job_dir`);
- `evaluation`: one per (policy, suite), child of what evaluated it (an evaluate job, a train_controller job,
  or a `hilma eval` run); the same metric and param names for every method, so they compare side by side.

Compare evaluations: search `tags.hilma.kind = 'evaluation'`, select the runs, Compare. `hilma ui` prints the
links."""


# Saved views of an experiment's runs table, as MLflow's own "Share" button saves one: an experiment tag
# `mlflow.sharedViewState.KEY` holding the table's search, sort and columns, opened by the URL's
# `viewStateShareKey=KEY` (hilma/ui_links.py prints those links).
SHARED_VIEW_TAG = "mlflow.sharedViewState."
EVALUATIONS_VIEW = "hilma-evaluations"
JOBS_VIEW = "hilma-jobs"
EVALUATION_COLUMNS = (
    [f"params.`{k}`" for k in ("method", "domain")]
    + [f"metrics.`{k}`" for k in ("success_rate", "success_rate_ci_low", "success_rate_ci_high",
                                 "success_rate_r30cm", "success_rate_r15cm", "avg_time_s", "final_dist_median_m",
                                 "falls", "attempts", "ee_rms_m", "ee_rms_stance_m", "vx_rmse", "vy_rmse",
                                 "yaw_rate_rmse")]
    + [f"params.`{k}`" for k in ("suite", "algorithm", "policy_hash", "seed")])
JOB_COLUMNS = [f"tags.`{k}`" for k in ("hilma.job_kind", "hilma.spec_hash", "hilma.cached", "hilma.pretrained")] + [
    "params.`seed`"]


RUN_NAME_COLUMN = "tags.`mlflow.runName`"


def _view(search: str, columns: list[str], order_by: str = "") -> str:
    """A runs-table view as MLflow's "Share" button stores it: search facets and the table's UI state (columns
    in this order, wide enough for their names)."""
    import json

    widths = {RUN_NAME_COLUMN: 330, **{c: max(90, 7 * len(c.split("`")[1]) + 24) for c in columns},
              "params.`method`": 210, "params.`domain`": 130}
    return json.dumps({"searchFilter": search, "orderByKey": order_by, "orderByAsc": not order_by,
                       "startTime": "ALL", "lifecycleFilter": "Active", "datasetsFilter": [],
                       "modelVersionFilter": "All Runs", "selectedColumns": columns,
                       "columnOrder": [RUN_NAME_COLUMN, *columns], "columnWidths": widths})


def shared_views() -> dict[str, str]:
    """The experiment tags of hilma's saved runs-table views: every evaluation (one row per policy and suite, its
    params and metrics as columns, best success first), and every job."""
    return {SHARED_VIEW_TAG + EVALUATIONS_VIEW: _view("tags.`hilma.kind` = 'evaluation'", EVALUATION_COLUMNS,
                                                      "metrics.`success_rate`"),
            SHARED_VIEW_TAG + JOBS_VIEW: _view("tags.`hilma.kind` = 'job'", JOB_COLUMNS)}


def experiment_tags() -> dict[str, str]:
    return {EXPERIMENT_KIND_TAG: EXPERIMENT_KIND, NOTE_TAG: EXPERIMENT_NOTE, **shared_views()}


def ensure_experiment_tags(c, exp) -> None:
    """Set hilma's experiment tags where they are missing or older (a store made before hilma set them)."""
    for key, value in experiment_tags().items():
        if exp.tags.get(key) != value:
            c.set_experiment_tag(exp.experiment_id, key, value)


def experiment_id(tracking_uri: str, name: str, artifacts: Path) -> str:
    c = client(tracking_uri)
    exp = c.get_experiment_by_name(name)
    if exp is None:
        # A server places artifacts itself (proxied: clients on every node upload through it); a local store in
        # the artifacts folder.
        location = None if is_server(tracking_uri) else artifact_location(artifacts)
        try:
            return c.create_experiment(name, artifact_location=location, tags=experiment_tags())
        except Exception:  # created concurrently by another process
            exp = c.get_experiment_by_name(name)
    ensure_experiment_tags(c, exp)
    return exp.experiment_id


def _named_items(d: list | tuple) -> list[tuple[str, Any]] | None:
    """A list of dicts each with a distinct `name` (the stages of a spec): (name, item) pairs, else None."""
    if not d or not all(isinstance(x, dict) and isinstance(x.get("name"), str) for x in d):
        return None
    names = [x["name"] for x in d]
    return list(zip(names, d)) if len(set(names)) == len(names) else None


def flatten(d: Any, prefix: str = "") -> dict[str, str]:
    """Flatten a nested spec dict into MLflow params: `stages.base_planner.budget.num_envs` -> '32'. A list of
    named items (a spec's stages) is keyed by name, as `--set` names them; any other list of dicts by index."""
    out: dict[str, str] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(d, (list, tuple)) and d and any(isinstance(x, (dict, list, tuple)) for x in d):
        for key, v in _named_items(d) or [(str(i), v) for i, v in enumerate(d)]:
            out.update(flatten(v, f"{prefix}.{key}"))
    else:
        out[prefix] = str(d)[:MAX_PARAM_LEN]
    return out


# Reopened runs whose killed attempt's metrics past the resumed checkpoint are still to be deleted: run id ->
# (last step kept, last time-axis step kept); None: keep nothing. Shared by every Run object of a run in this
# process (rsl-rl's writer opens its own), and applied before the first new metric is written.
_PENDING_TRUNCATION: dict[str, tuple[int | None, float | None]] = {}
# Reopened runs in a store that cannot delete metric points (an MLflow server, a file store): run id -> key ->
# the last step the killed attempt logged. The resumed attempt sends only points past it, so that each step has
# one point: a resumed job computes the same values again (exact resume), so what is kept is what it would log.
_LOGGED_BEFORE: dict[str, dict[str, int]] = {}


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

    def adopted_history(self) -> None:
        """The points logged so far are an earlier attempt's (a parked job's history, hilma/run/park.py): from
        here on the run is treated as reopened, so that `resumed_at` drops those past the checkpoint."""
        self.flush()
        self.reopened = True
        _PENDING_TRUNCATION[self.run_id] = (None, None)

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
            logged = last_steps(self.tracking_uri, self.run_id)
            _LOGGED_BEFORE[self.run_id] = logged
            where = "from the start" if step is None else f"past step {step}"
            self.set_tags({"hilma.metrics_of_killed_attempt_after_step": "-1" if step is None else str(step)})
            store = "MLflow server" if is_server(self.tracking_uri) else f"{self.tracking_uri.split(':')[0]} store"
            print(f"[tracking] {store}: metric points cannot be deleted, so run {self.run_id} keeps the killed "
                  f"attempt's points {where} and gets the resumed attempt's only past them (up to step "
                  f"{max(logged.values(), default=-1)})", flush=True)

    def _unlogged(self, batch: list) -> list:
        """`batch` without the points the killed attempt of a reopened run logged already (see _LOGGED_BEFORE)."""
        before = _LOGGED_BEFORE.get(self.run_id)
        if not before:
            return batch
        return [m for m in batch if m.step > before.get(m.key, -1)]

    @classmethod
    def create(cls, tracking_uri: str, experiment: str, artifacts: Path, name: str,
               tags: dict[str, str], parent_run_id: str | None = None) -> "Run":
        c = client(tracking_uri)
        tags = dict(tags)
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        run = c.create_run(experiment_id(tracking_uri, experiment, artifacts), run_name=name, tags=tags)
        return cls(tracking_uri, run.info.run_id)

    def child(self, name: str, tags: dict[str, str], start_time_ms: int | None = None) -> "Run":
        """A new run under this one, in its experiment."""
        exp = self.client.get_run(self.run_id).info.experiment_id
        run = self.client.create_run(exp, run_name=name, tags={**tags, "mlflow.parentRunId": self.run_id},
                                     start_time=start_time_ms)
        return type(self)(self.tracking_uri, run.info.run_id)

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
        self._metrics = self._unlogged(self._metrics)
        while self._metrics:
            batch, self._metrics = self._metrics[:1000], self._metrics[1000:]
            self.client.log_batch(self.run_id, metrics=batch)

    def artifact(self, path: Path | str, subdir: str | None = None) -> None:
        path = Path(path)
        if path.is_dir():
            self.client.log_artifacts(self.run_id, str(path), subdir)
        elif path.exists():
            self.client.log_artifact(self.run_id, str(path), subdir)

    def end(self, status: str = "FINISHED", end_time_ms: int | None = None) -> None:
        self.flush()
        if status == "FINISHED":
            self._truncate()  # a reopened run that completed without logging keeps nothing of its killed attempt
        else:  # failed before it said where it resumed: the next attempt decides
            _PENDING_TRUNCATION.pop(self.run_id, None)
        _LOGGED_BEFORE.pop(self.run_id, None)
        self.client.set_terminated(self.run_id, status, end_time=end_time_ms)


# ---------------------------------------------------------------- runs and what they are

KIND_TAG = "hilma.kind"  # experiment | job | evaluation | eval (a `hilma eval`) | sweep_point
EVALUATION = "evaluation"
CACHED_TAG = "hilma.cached"
# An evaluation run's params, the same for every method and both paths (an evaluate job, `hilma eval`).
EVALUATION_PARAMS = ("method", "policy_hash", "policy_kind", "algorithm", "policy_job", "suite", "domain", "seed",
                     "attempts")
# Numbers of a result dict that describe the protocol, not the outcome: params `protocol.KEY`, not metrics.
PROTOCOL_KEYS = ("seed", "num_envs", "episode_length_s", "resample_interval_s", "transient_excluded_s",
                 "success_radius_m", "precision_radii_m")


def evaluation_metrics(result: dict[str, Any]) -> dict[str, float]:
    """An evaluation's metrics: every number of its result dict (`success_rate`, `success_rate_ci_low`, ...,
    `avg_time_s`, `falls`; the tracking errors of a controller suite) but the protocol's; a None (no success,
    so no average time) is NaN, so that every evaluation of a suite has the same keys. Bools, text, lists and
    the per-attempt rows are not metrics."""
    import math

    out: dict[str, float] = {}
    for k, v in result.items():
        if k in PROTOCOL_KEYS or isinstance(v, bool):
            continue
        if v is None:
            out[k] = math.nan
        elif isinstance(v, (int, float)):
            out[k] = float(v)
    return out


def _param_text(v: Any) -> str:
    """A param's text: a list as `0.3, 0.15` (MLflow's compare page shows a JSON list one item per line)."""
    return (", ".join(map(str, v)) if isinstance(v, (list, tuple)) else str(v))[:MAX_PARAM_LEN]


def _eval_note(identity: dict[str, str], result: dict[str, Any], suite: str, domain: str) -> str:
    lines = [f"**{identity['method']}** (job `{identity.get('policy_job', '?')}`, hash `{identity['policy_hash']}`, "
             f"{identity.get('algorithm', '?')}, seed {identity.get('seed', '?')}) on **{domain}** "
             f"(protocol of suite `{suite}`)."]
    if isinstance(result.get("summary"), str):
        lines.append(result["summary"])
    elif isinstance(result.get("success_rate"), (int, float)):
        lo, hi = result.get("success_rate_ci_low"), result.get("success_rate_ci_high")
        ci = f" (95% CI {100 * lo:.0f}-{100 * hi:.0f}%)" if isinstance(lo, float) and isinstance(hi, float) else ""
        n = result.get("attempts")
        lines.append(f"Success {100 * result['success_rate']:.1f}%{ci}" + (f" of {n} attempts" if n else "") + ".")
    return "\n\n".join(lines)


def log_evaluation(parent: Run, result: dict[str, Any], identity: dict[str, str], *, suite: str, domain: str,
                   evaluated_by: str, smoke: bool = False, files: Iterable[tuple[Path | str, str | None]] = (),
                   extra_tags: dict[str, str] | None = None) -> Run:
    """One evaluation of one policy on one suite as a child run of `parent` (whatever evaluated it): the one
    scheme of `hilma run` and `hilma eval` alike.

    Run name `eval METHOD on DOMAIN`; params EVALUATION_PARAMS (+ `protocol.KEY`); metrics
    `evaluation_metrics(result)` at step 0; tags `hilma.kind = evaluation`, `hilma.method`, `hilma.suite`,
    `hilma.domain`, `hilma.policy_hash`, `hilma.evaluated_by`; the result dict as `result.json` and `files`
    ((path, artifact folder) pairs: plots, a video). An evaluation of the same policy on the same suite logged
    under `parent` before (a killed and resumed job evaluating again) is replaced."""
    import json
    import math
    import tempfile

    method, policy_hash = identity["method"], identity["policy_hash"]
    key = f"{method}|{policy_hash}|{suite}|{domain}"
    earlier = parent.client.search_runs(
        [parent.client.get_run(parent.run_id).info.experiment_id],
        f"tags.`mlflow.parentRunId` = '{parent.run_id}' and tags.`{KIND_TAG}` = '{EVALUATION}'")
    for r in earlier:
        if r.data.tags.get("hilma.eval_key") == key:
            parent.client.delete_run(r.info.run_id)
    attempts = result.get("attempts", result.get("episodes"))
    params = {"method": method, "policy_hash": policy_hash, "policy_kind": identity.get("policy_kind", "?"),
              "algorithm": identity.get("algorithm", "?"), "policy_job": identity.get("policy_job", "?"),
              "suite": suite, "domain": domain, "seed": str(identity.get("seed", "?")),
              "attempts": "?" if attempts is None else str(attempts)}
    params.update({f"protocol.{k}": _param_text(result[k]) for k in PROTOCOL_KEYS if k in result})
    tags = {KIND_TAG: EVALUATION, "hilma.method": method, "hilma.suite": suite, "hilma.domain": domain,
            "hilma.policy_hash": policy_hash, "hilma.evaluated_by": evaluated_by, "hilma.eval_key": key,
            "hilma.smoke": str(smoke), "hilma.git_commit": git_commit(),
            NOTE_TAG: _eval_note(identity, result, suite, domain), **(extra_tags or {})}
    took = result.get("wall_s")
    started = int((time.time() - took) * 1000) if isinstance(took, (int, float)) and took >= 0 else None
    run = parent.child(f"eval {method} on {domain}", tags, started)
    try:
        run.log_params(params)
        run.metrics(evaluation_metrics(result), 0)
        for path, folder in files:
            run.artifact(path, folder)
        with tempfile.TemporaryDirectory() as tmp:
            clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in result.items()}
            (Path(tmp) / "result.json").write_text(json.dumps(clean, indent=1, default=str))
            run.artifact(Path(tmp) / "result.json")
        run.end()
    except BaseException:
        run.end("FAILED")
        raise
    return run


def find_cached_run(tracking_uri: str, job_hash: str):
    """The run a `hilma run` logged for a job it found completed (`hilma.cached = true`), in any experiment of
    the store; None if there is none."""
    from mlflow.entities import ViewType

    c = client(tracking_uri)
    ids = [e.experiment_id for e in c.search_experiments(view_type=ViewType.ACTIVE_ONLY)]
    for i in range(0, len(ids), 100):
        found = c.search_runs(ids[i : i + 100], f"tags.`hilma.spec_hash` = '{job_hash}' and "
                                                f"tags.`{CACHED_TAG}` = 'true'", max_results=1)
        if found:
            return found[0]
    return None


def run_exists(tracking_uri: str, run_id: str | None, job_hash: str) -> bool:
    """Whether the store holds `run_id` as the live run of the job `job_hash` (the job ran into this store)."""
    from mlflow.exceptions import MlflowException

    if not run_id:
        return False
    try:
        r = client(tracking_uri).get_run(run_id)
    except MlflowException:
        return False
    return r.info.lifecycle_stage == "active" and r.data.tags.get("hilma.spec_hash") == job_hash


def metric_history(tracking_uri: str, run_id: str) -> dict[str, list[list[float]]]:
    """Every metric of a run as key -> [[step, value], ...] (by step): what `hilma ship` keeps as metrics.json."""
    c = client(tracking_uri)
    out: dict[str, list[list[float]]] = {}
    for key in sorted(c.get_run(run_id).data.metrics):
        points = sorted(c.get_metric_history(run_id, key), key=lambda m: (m.step, m.timestamp))
        out[key] = [[int(m.step), float(m.value)] for m in points]
    return out


def last_steps(tracking_uri: str, run_id: str) -> dict[str, int]:
    """Each metric key of a run -> the highest step it has a point at."""
    c = client(tracking_uri)
    return {key: max((int(m.step) for m in c.get_metric_history(run_id, key)), default=-1)
            for key in c.get_run(run_id).data.metrics}


def delete_metrics_after(tracking_uri: str, run_id: str, step: int | None, time_s: float | None = None) -> int | None:
    """Delete a run's metric points past a checkpoint: step > `step` (every point if None); for keys on rsl-rl's
    time axis (`*/time`) step > `time_s` (every point if None). The number deleted; None where the store cannot.

    MLflow has no API to delete metric points (mlflow/mlflow#2973, open): for a SQL store (sqlite, the default,
    or a database) this deletes the rows of its `metrics` table in the store's own SQLAlchemy session and
    recomputes the run's `latest_metrics` rows of the keys touched (the values search and the run page show),
    in one transaction. Other stores (a tracking server over REST, a file store) cannot: None (Run.resumed_at then
    keeps the killed attempt's points and sends the resumed attempt's only past them)."""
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


# Every NavLoad training job's training-sim success, with the environment samples used so far beside it at the same
# step: a chart of TRAIN_SUCCESS_CURVE against the metric SAMPLES_KEY lines methods up by sample cost (Table I).
TRAIN_SUCCESS_CURVE = "train_success_rate"
SAMPLES_KEY = "samples"


class MlflowLogWriter(LogWriter):
    """rsl-rl-lib LogWriter that sends scalars to an MLflow run (no tensorboard)."""

    def __init__(self, log_dir: str | None = None, tracking_uri: str = "", run_id: str = "",
                 time_offset_s: float = 0.0, curves: dict[str, str] | None = None, samples_per_it: int = 0,
                 **_: Any):
        self.log_dir = log_dir
        self.run = Run(tracking_uri, run_id) if run_id else None
        self.last: dict[str, float] = {}
        # rsl-rl counts its time axis from 0 in each process: a resumed job's goes on from the checkpoint's
        self.time_offset_s = float(time_offset_s)
        # {rsl-rl tag: key}: the tag again under a name every method shares, with SAMPLES_KEY beside it
        # (TRAIN_SUCCESS_CURVE); a run that lacks them for points logged before (an older writer) gets them.
        self.curves, self.samples_per_it = dict(curves or {}), int(samples_per_it)
        if self.run is not None and self.curves:
            self._fill_curves()

    def _fill_curves(self) -> None:
        self.run._truncate()  # a resumed run first drops what its killed attempt logged past the checkpoint
        for tag, key in self.curves.items():
            have = {m.step for m in self.run.client.get_metric_history(self.run.run_id, key)}
            for m in self.run.client.get_metric_history(self.run.run_id, tag):
                if m.step not in have:
                    self._curve_point(key, m.value, m.step)
        self.run.flush()

    def _curve_point(self, key: str, value: float, step: int) -> None:
        self.run.metric(key, value, step)
        self.run.metric(SAMPLES_KEY, float(step * self.samples_per_it), step)

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        value = float(scalar_value)
        self.last[tag] = value
        if self.run is not None:
            if tag.endswith(TIME_AXIS_SUFFIX):
                global_step = int(global_step + self.time_offset_s)
            self.run.metric(tag, value, global_step)
            if tag in self.curves:
                self._curve_point(self.curves[tag], value, int(global_step))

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
