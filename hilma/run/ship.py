"""Ship a completed job as `pretrained:NAME`: weights, resolved spec, hash, reports and a retraining recipe."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from hilma.errors import HilmaUserError
from hilma.store import RESULT_FILE, ArtifactStore, JobResult, pretrained_root, read_job_spec, read_result
from hilma.storage import PREVIOUS_SUFFIX, atomic_write_bytes, atomic_write_json, read_json

SHIPPED = ("result.json", "spec.json", "progress.json", "policy", "eval", "checkpoints", "table.md", "table.csv",
           "results.json", "plots", "prior_data.pt")
MAX_FILE_MB = 25.0  # a repo carries shipped jobs: a replay buffer of 10^5+ transitions stays behind


def ship(job: str, name: str, artifacts: Path, spec_file: str, to: Path | None = None, note: str = "") -> Path:
    """Copy the job (a hash under artifacts/jobs or a job directory) to <to or artifacts/pretrained>/NAME, with its
    training curve as metrics.json (key -> [[step, value], ...], read from the job's MLflow run): a `hilma run`
    that finds the shipped job cached logs it as a run with that curve (hilma/run/cached_runs.py)."""
    from hilma.run.cached_runs import METRICS_FILE, shipped_curve
    from hilma.tracking import default_tracking_uri

    store = ArtifactStore(artifacts)
    src = Path(job) if Path(job).is_dir() else store.job_dir(job)
    result = read_result(src)
    if result is None:
        raise HilmaUserError(f"{job}: not a completed job (no completed {RESULT_FILE} in {src})")
    dst = (to or pretrained_root()) / name
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    left: list[str] = []

    def too_big(folder: str, names: list[str]) -> list[str]:
        big = [n for n in names if (Path(folder) / n).is_file() and _mb(Path(folder) / n) > MAX_FILE_MB]
        left.extend(f"`{(Path(folder) / n).relative_to(src)}` ({_mb(Path(folder) / n):.0f} MB)" for n in big)
        return big + [n for n in names if _spare(n)]

    for item in SHIPPED:
        p = src / item
        if p.is_dir():
            shutil.copytree(p, dst / item, ignore=too_big)
        elif p.exists() and not too_big(str(src), [item]):
            shutil.copy2(p, dst / item)
    curve, no_curve = shipped_curve(src, result, default_tracking_uri(artifacts))
    if curve is not None:
        atomic_write_json(dst / METRICS_FILE, curve)
    text = report(result, read_job_spec(src).seed, name, spec_file) + lineage_section(src, store)
    text += curve_section(curve, no_curve, METRICS_FILE)
    if left:
        text += (f"\n## Not shipped\n\nFiles over {MAX_FILE_MB:.0f} MB stay in the job directory: "
                 + ", ".join(left) + ". The policy does not need them; resuming or extending this job does.\n")
    if note:
        text += f"\n## Notes\n\n{note}\n"
    atomic_write_bytes(dst / "REPORT.md", text.encode())
    return dst


def curve_section(curve: dict | None, why_not: str, file_name: str) -> str:
    if curve is None:
        return f"\n## Training curve\n\nNot shipped: {why_not}.\n"
    keys = ", ".join(f"`{k}`" for k in sorted(curve)[:4]) + (", ..." if len(curve) > 4 else "")
    return (f"\n## Training curve\n\n`{file_name}`: {len(curve)} metrics of the job's MLflow run "
            f"({sum(len(v) for v in curve.values()):,} points){': ' + keys if curve else ''}.\n")


def _spare(name: str) -> bool:
    """A previous checkpoint or a damaged file set aside (hilma.storage): the job's, not the shipped policy's."""
    return name.endswith(PREVIOUS_SUFFIX) or ".corrupt-" in name


def _mb(path: Path) -> float:
    return path.stat().st_size / 2**20


def lineage_section(src: Path, store: ArtifactStore) -> str:
    """Budget extensions this job continued (hilma.run.jobs.ppo_loop.continue_from_lineage), oldest last."""
    rows, d = [], src
    while True:
        progress = read_json(d / "progress.json") or {}
        parent = progress.get("continued_from")
        if not parent:
            break
        parent_dir = store.job_dir(parent)
        budget = read_job_spec(parent_dir).stage.budget.iterations if (parent_dir / "spec.json").exists() else "?"
        res = read_result(parent_dir)
        commit = res.git_commit if res is not None and res.git_commit else "not recorded"
        rows.append(f"- continued `{d.name}` from job `{parent}` (budget {budget} iterations) at iteration "
                    f"{progress.get('continued_at', '?')}; that job's commit: `{commit}`")
        d = parent_dir
    return ("## Lineage (budget extensions)\n\n" + "\n".join(rows) + "\n") if rows else ""


def report(result: JobResult, seed, name: str, spec_file: str) -> str:
    """The shipped policy's card: how it was made, what it costs, what it scores."""
    lines = [f"# pretrained:{name}", "",
             f"- job: `{result.job}` ({result.kind}), spec hash `{result.hash}`",
             f"- retrain: `hilma run {spec_file}` (the runner's cache treats this folder as that job's result)",
             f"- seed: {seed}; code commit: `{result.git_commit or 'unknown'}`",
             f"- wall time: {result.wall_s or 0:.0f} s for the last attempt"
             + (f", {result.train_wall_s:.0f} s of training in all" if result.train_wall_s is not None else ""),
             f"- samples: {result.samples or 0:,}", f"- finished: {result.finished_at or '?'}",
             f"- shipped: {time.strftime('%Y-%m-%d')}", ""]
    ev = result.extra("eval")
    if ev:
        lines += ["## Evaluation", "", ev.get("summary", ""), ""]
        lines += [f"- {k}: {ev[k]:.4f}" for k in ("ee_rms_m", "ee_rms_stance_m", "vx_rmse", "vy_rmse",
                                                  "yaw_rate_rmse") if isinstance(ev.get(k), (int, float))]
        lines += [f"- falls: {ev.get('falls')} of {ev.get('episodes')} episodes", ""]
    if result.table:
        lines += ["## Evaluation", "", result.table, ""]
    return "\n".join(lines)
