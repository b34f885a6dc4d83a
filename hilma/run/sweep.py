"""A sweep's run records: an MLflow child run per point under the experiment's parent run (tag
`hilma.sweep_point`, a param per swept field, the point's evaluation numbers as metrics, so MLflow's compare view
shows the spread), job runs under their point's run, and the evaluations aggregated per method over seeds
(`experiments/<name>/sweep.md` and `sweep.json`, hilma/eval/aggregate.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hilma import tracking
from hilma.compile.graph import Job, JobGraph
from hilma.eval.aggregate import PolicyJob, SweepEvaluation, aggregate, sweep_json, sweep_markdown
from hilma.spec.sweep import format_value
from hilma.storage import atomic_write_bytes, atomic_write_json
from hilma.store import JobResult

POINT_TAG = "hilma.sweep_point"
SHARED = "shared"
SWEEP_FILE = "sweep.md"
SWEEP_JSON = "sweep.json"
MAX_TAG_LEN = 5000


def job_tags(job: Job) -> dict[str, str]:
    """A job run's sweep tags: its point, or `shared` and the points that share it. None outside a sweep."""
    if not job.points:
        return {}
    if len(job.points) == 1:
        return {POINT_TAG: job.points[0]}
    return {POINT_TAG: SHARED, "hilma.sweep_points": "; ".join(job.points)[:MAX_TAG_LEN]}


def report_path(artifacts: Path, experiment: str) -> Path:
    return Path(artifacts) / "experiments" / experiment / SWEEP_FILE


def start_point_runs(graph: JobGraph, tracking_uri: str, artifacts: Path,
                     parent: tracking.Run) -> dict[str, tracking.Run]:
    """One child run of `parent` per point (none outside a sweep)."""
    if graph.sweep is None:
        return {}
    sw = graph.sweep
    path_of = {label: path for path, label, _ in sw.axes}
    parent.set_tags({"hilma.sweep": " x ".join(p for p, _, _ in sw.axes)[:MAX_TAG_LEN],
                     "hilma.sweep_size": str(len(sw.points))})
    runs: dict[str, tracking.Run] = {}
    for label, values in zip(sw.points, sw.point_values):
        run = tracking.Run.create(tracking_uri, graph.experiment, artifacts, f"sweep point {label}",
                                  {POINT_TAG: label, tracking.KIND_TAG: "sweep_point",
                                   "hilma.job_kind": "sweep_point",
                                   "hilma.experiment": graph.experiment, "hilma.spec_hash": graph.hash,
                                   "hilma.smoke": str(graph.smoke), "hilma.git_commit": tracking.git_commit()},
                                  parent.run_id)
        run.log_params({"sweep.point": label, **{f"sweep.{path_of[k]}": format_value(v)[:tracking.MAX_PARAM_LEN]
                                                 for k, v in values}})
        runs[label] = run
    return runs


def parent_run_id(job: Job, parent: tracking.Run, points: dict[str, tracking.Run]) -> str:
    """A job of one point runs under that point's run; a shared job (or any outside a sweep) under the parent."""
    if len(job.points) == 1 and job.points[0] in points:
        return points[job.points[0]].run_id
    return parent.run_id


def _numbers(d: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in d.items() if isinstance(v, (int, float)) and v is not None}


def point_metrics(graph: JobGraph, results: dict[str, JobResult], point: str) -> dict[str, float]:
    """The numbers of a point's jobs: `eval/POLICY/DOMAIN/KEY` of its evaluations, `STAGE/KEY` of job metrics."""
    out: dict[str, float] = {}
    for job in graph.jobs:
        res = results.get(job.name)
        if point not in job.points or res is None:
            continue
        for row in res.extra("results") or []:
            for k, v in _numbers(row).items():
                out[f"eval/{row.get('policy')}/{row.get('domain')}/{k}"] = v
        metrics = res.extra("metrics")
        if isinstance(metrics, dict):
            out.update({f"{job.stage_name}/{k}": v for k, v in _numbers(metrics).items()})
    return out


def evaluations(graph: JobGraph, results: dict[str, JobResult]) -> list[SweepEvaluation]:
    """The completed evaluate jobs of a sweep, each with the job behind each policy it evaluated."""
    assert graph.sweep is not None
    out = []
    for job in graph.jobs:
        res = results.get(job.name)
        if job.kind != "evaluate" or res is None or not res.extra("results"):
            continue
        policies = {stage: PolicyJob(graph.job(name).name, graph.job(name).variant)
                    for stage, name in zip(job.input_names, job.needs)}
        own_labels = {label for path, label, _ in graph.sweep.axes if path.startswith(f"stages.{job.stage_name}.")}
        own = tuple((k, v) for k, v in job.variant if k in own_labels)
        out.append(SweepEvaluation({"results": res.extra("results")}, policies, own))
    return out


def sweep_report(graph: JobGraph, results: dict[str, JobResult]) -> tuple[str, list[dict[str, Any]]]:
    """sweep.md's text (the points, their jobs, the aggregated evaluations) and sweep.json's methods."""
    sw = graph.sweep
    assert sw is not None
    axes = " x ".join(f"{p}=[{', '.join(map(format_value, v))}]" for p, _, v in sw.axes)
    lines = [f"# Sweep of {graph.experiment}: {len(sw.points)} points over {axes}", ""]
    if sw.note:
        lines += [sw.note, ""]
    shared = [j for j in graph.jobs if len(j.points) == len(sw.points) and len(sw.points) > 1]
    if shared:
        lines += ["Shared by every point: " + ", ".join(f"{j.name} ({j.hash})" for j in shared) + ".", ""]
    lines += ["| point | job | hash | result |", "|---|---|---|---|"]
    for point in sw.points:
        for j in graph.jobs:
            if point in j.points and j not in shared:
                res = results.get(j.name)
                what = "not run" if res is None else (res.summary.strip().splitlines() or ["completed"])[0]
                if res is not None and j.kind == "evaluate":
                    what = "completed (below)"
                lines.append(f"| {point} | {j.name} | {j.hash} | {what.replace('|', '/')} |")
    lines.append("")
    methods = aggregate(evaluations(graph, results), sw.seed_axes)
    if methods:
        lines.append(sweep_markdown(methods, "Evaluations per method"))
    else:
        lines.append("No evaluation results in this sweep: nothing to aggregate.\n")
    return "\n".join(lines), sweep_json(methods)


def finish_sweep(graph: JobGraph, results: dict[str, JobResult], exp_dir: Path, parent: tracking.Run,
                 points: dict[str, tracking.Run], status: str, log) -> None:
    """Metrics onto each point's run and end it; write sweep.md / sweep.json onto the parent run. A failure here
    is logged, never raised over the run's own outcome."""
    if graph.sweep is None:
        return
    try:
        for label, run in points.items():
            run.metrics(point_metrics(graph, results, label), 0)
            run.end(status)
        text, methods = sweep_report(graph, results)
        atomic_write_bytes(exp_dir / SWEEP_FILE, text.encode())
        atomic_write_json(exp_dir / SWEEP_JSON, {"experiment": graph.experiment, "hash": graph.hash,
                                                 "points": list(graph.sweep.points), "methods": methods})
        parent.artifact(exp_dir / SWEEP_FILE)
        parent.artifact(exp_dir / SWEEP_JSON)
    except Exception as exc:  # the report is a view of results that are kept either way
        log(f"[sweep] could not write the sweep report: {type(exc).__name__}: {exc}")
