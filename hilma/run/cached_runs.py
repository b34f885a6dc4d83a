"""Jobs a `hilma run` finds completed (in its artifacts root or shipped as artifacts/pretrained/NAME) appear in the
tracking store as runs too: one child run per job and store (tag `hilma.cached = true`, `hilma.job_dir` its
folder), with the job's training curve where its folder ships one (`metrics.json`, written by `hilma ship`), else
its result's summary numbers (said in tag `hilma.curve`), and its evaluations as child runs of their own."""

from __future__ import annotations

import calendar
import math
import time
from pathlib import Path
from typing import Any

from hilma import tracking
from hilma.compile.graph import Job, JobGraph
from hilma.eval.policy_ref import policy_identity
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.store import JobResult
from hilma.storage import read_json

METRICS_FILE = "metrics.json"  # a shipped job's metric history: key -> [[step, value], ...]
JOB_PARAM_FIELDS = {"stage", "robot", "sim", "gait", "residual", "seed"}  # a job run's params (its spec's sections)
NO_CURVE = (f"none: this folder has no {METRICS_FILE} (shipped before `hilma ship` kept the curve); the run has "
            "the result's summary numbers only")


def job_run_name(job: Job) -> str:
    """`rlpd_planner s0 @8d07a8`: the stage, its seed, its hash."""
    return f"{job.name} s{job.spec.seed} @{job.hash[:6]}"


def job_params(job: Job) -> dict[str, str]:
    return tracking.flatten(job.spec.model_dump(mode="json", include=JOB_PARAM_FIELDS))


def read_metrics_file(folder: Path) -> dict[str, list[tuple[int, float]]] | None:
    """metrics.json of a job folder as key -> [(step, value), ...] (null values: NaN); None if absent or unusable."""
    raw = read_json(Path(folder) / METRICS_FILE)
    if not isinstance(raw, dict):
        return None
    out: dict[str, list[tuple[int, float]]] = {}
    try:
        for key, points in raw.items():
            out[str(key)] = [(int(s), math.nan if v is None else float(v)) for s, v in points]
    except (TypeError, ValueError):
        return None
    return out


def _time_ms(res: JobResult) -> tuple[int | None, int | None]:
    """(start, end) of the job's last attempt in ms, from its result (None where it does not say)."""
    if not res.finished_at:
        return None, None
    try:
        end = calendar.timegm(time.strptime(res.finished_at[:19], "%Y-%m-%dT%H:%M:%S"))
        offset = res.finished_at[19:]  # +0000
        if offset:
            sign = -1 if offset[0] == "-" else 1
            end -= sign * (int(offset[1:3]) * 3600 + int(offset[3:5]) * 60)
    except (ValueError, IndexError):
        return None, None
    return int((end - (res.wall_s or 0.0)) * 1000), int(end * 1000)


def _numbers(d: dict) -> dict[str, float]:
    return {str(k): float(v) for k, v in d.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}


def _summary_metrics(res: JobResult) -> list[tuple[dict[str, float], int]]:
    """What a result without a curve says of its training, as (metrics, step): its numbers at step 0, and a
    controller's last-iteration training metrics (`Train/mean_reward`, ...) at its last iteration (rsl-rl's
    `*/time` keys at the seconds trained)."""
    out = [(_numbers(res.dump()), 0)]
    last = _numbers(res.extra("train_metrics") or {})
    on_time = {k: v for k, v in last.items() if k.endswith(tracking.TIME_AXIS_SUFFIX)}  # step = seconds trained
    if last:
        out.append(({k: v for k, v in last.items() if k not in on_time}, int(res.extra("iterations") or 0)))
    if on_time:
        out.append((on_time, int(res.train_wall_s or 0)))
    return out


def _evaluations(graph: JobGraph, job: Job, res: JobResult) -> list[tuple[dict, dict, str, str, list]]:
    """(result, identity, suite, domain, files) of every evaluation the cached job made."""
    out = []
    if job.kind == "evaluate":
        by_stage = {stage: graph.job(name) for stage, name in zip(job.input_names, job.needs)}
        navload = [name for name, s in job.spec.suites.items() if s.kind == "navload"]
        for row in res.extra("results") or []:
            row = dict(row)
            identity = row.pop("identity", None)
            policy = str(row.get("policy", "?"))
            if identity is None and policy in by_stage:
                needed = by_stage[policy]
                identity = policy_identity(policy, needed.hash, needed.spec)
            if identity is None:
                continue
            domain = str(row.get("domain", "?"))
            suite = str(row.get("suite") or (domain if domain != TRAIN_DOMAIN else
                                             (navload[0] if navload else "default")))
            png = res.path / "plots" / f"{policy}_{domain}.png"
            out.append((row, identity, suite, domain, [(png, "plots")] if png.exists() else []))
    ev = res.extra("eval")
    if job.kind == "train_controller" and isinstance(ev, dict):
        suite = str(ev.get("suite", "?"))
        plots = [(res.path / p, "plots") for p in ev.get("plots") or [] if (res.path / p).exists()]
        out.append((ev, policy_identity(job.name, job.hash, job.spec), suite, suite, plots))
    return out


def log_cached_job(graph: JobGraph, job: Job, res: JobResult, tracking_uri: str, parent_run_id: str,
                   commit: str) -> tuple[str, bool]:
    """(the job's run id in this store, whether it was logged now). A job that ran into this store has its own
    run; one found completed elsewhere gets a `hilma.cached` run once per store (looked up by spec hash)."""
    if tracking.run_exists(tracking_uri, res.mlflow_run_id, job.hash):
        return str(res.mlflow_run_id), False
    found = tracking.find_cached_run(tracking_uri, job.hash)
    if found is not None:
        return found.info.run_id, False
    curve = read_metrics_file(res.path)
    where = f"pretrained:{res.pretrained}" if res.pretrained else "this artifacts root"
    folder = res.url or str(res.path)  # in an object store: its URL there (res.path is a staged copy)
    tags = {tracking.KIND_TAG: "job", tracking.CACHED_TAG: "true", "hilma.spec_hash": job.hash,
            "hilma.job_kind": job.kind, "hilma.job": job.name, "hilma.experiment": graph.experiment,
            "hilma.git_commit": res.git_commit or "unknown", "hilma.logged_at_commit": commit,
            "hilma.smoke": str(job.spec.smoke), "hilma.job_dir": folder,
            "hilma.curve": (f"{METRICS_FILE}: {len(curve)} metric{'s' if len(curve) != 1 else ''}, "
                            f"{sum(len(v) for v in curve.values())} points") if curve else NO_CURVE,
            tracking.NOTE_TAG: (f"Job `{job.name}` ({job.kind}, hash `{job.hash}`) found completed ({where}), not "
                                f"run again: its folder is `{folder}`. " + (res.summary or "").strip()
                                + ("" if curve else f"\n\nTraining curve: {NO_CURVE}."))}
    if res.pretrained:
        tags["hilma.pretrained"] = res.pretrained
    if res.mlflow_run_id:
        tags["hilma.source_run_id"] = res.mlflow_run_id  # its run in the store it was trained into
    start, end = _time_ms(res)
    run = tracking.Run(tracking_uri, parent_run_id).child(
        job_run_name(job) + (f" (pretrained:{res.pretrained})" if res.pretrained else " (cached)"), tags, start)
    status = "FAILED"
    try:
        run.log_params(job_params(job))
        if curve:
            for key, points in curve.items():
                for step, value in points:
                    run.metric(key, value, step)
        else:
            for values, step in _summary_metrics(res):
                run.metrics(values, step)
        for name in ("spec.json", "result.json", "REPORT.md", METRICS_FILE, "table.md", "table.csv"):
            run.artifact(res.path / name)
        run.flush()
        for row, identity, suite, domain, files in _evaluations(graph, job, res):
            tracking.log_evaluation(run, row, identity, suite=suite, domain=domain, smoke=job.spec.smoke,
                                    evaluated_by=f"{job.kind} job {job.name} @{job.hash} (cached)", files=files)
        status = "FINISHED"
    finally:
        run.end(status, end_time_ms=end if status == "FINISHED" else None)
    return run.run_id, True


def log_cached_jobs(graph: JobGraph, cached: dict[str, JobResult], tracking_uri: str, parent_of, commit: str,
                    log) -> dict[str, str]:
    """log_cached_job for every cached job (`parent_of(job)`: the run id it goes under); job name -> run id. A
    failure is one line, never the run's own outcome."""
    out: dict[str, str] = {}
    for name, res in cached.items():
        job = graph.job(name)
        try:
            run_id, new = log_cached_job(graph, job, res, tracking_uri, parent_of(job), commit)
        except Exception as exc:  # noqa: BLE001 - a view of a result that is kept either way
            log(f"[cache] {name}: could not log its MLflow run: {type(exc).__name__}: {exc}")
            continue
        out[name] = run_id
        if new:
            log(f"[cache] {name}: logged as MLflow run {run_id} (hilma.cached)")
    return out


def shipped_curve(job_dir: Path, result: JobResult, default_uri: str) -> tuple[dict[str, Any] | None, str]:
    """The metric history `hilma ship` writes as metrics.json, read from the job's MLflow run (its
    mlflow_run.json names the store), else the folder's own metrics.json; (None, why) where there is none."""
    record = read_json(Path(job_dir) / "mlflow_run.json")
    uri = record.get("tracking_uri") if isinstance(record, dict) else None
    run_id = (record.get("run_id") if isinstance(record, dict) else None) or result.mlflow_run_id
    why = "the job has no MLflow run recorded"
    if run_id:
        uri = uri or default_uri
        try:
            history = tracking.metric_history(uri, str(run_id))
            return {k: [[s, v if math.isfinite(v) else None] for s, v in pts] for k, pts in history.items()}, ""
        except Exception as exc:  # noqa: BLE001 - another store, gone
            why = f"its MLflow run {run_id} is not readable in {uri} ({type(exc).__name__})"
    own = read_metrics_file(job_dir)
    if own is not None:
        return {k: [[s, v if math.isfinite(v) else None] for s, v in pts] for k, pts in own.items()}, ""
    return None, why
