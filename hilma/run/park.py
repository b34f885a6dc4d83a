"""Park an unfinished job in the repository so that another machine resumes it: its newest readable checkpoint,
its spec, its progress record and its metric history go to artifacts/parked/HASH, committed with the code as
shipped jobs are. A job that starts with no checkpoint of its own and finds its parked copy resumes from it, and
its new MLflow run gets the parked history up to that checkpoint (what came after it is dropped, as for a job
resumed after a kill)."""

from __future__ import annotations

import json
import shutil
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from hilma.errors import HilmaUserError, choices
from hilma.store import CHECKPOINT_DIR, RESULT_FILE, SPEC_FILE, ArtifactStore, parked_root
from hilma.storage import PREVIOUS_SUFFIX, atomic_write_bytes, atomic_write_json, load_checkpoint, read_json

PARKED_FILE = "parked.json"  # what was parked, when, where, at which commit
PARKED_METRICS = "metrics.json"  # the job's MLflow metric history: key -> [[step, value], ...]
ADOPT_METRICS = "parked_metrics.json"  # in a job folder seeded from its parked copy, until its run has them
CARRIED = ("spec.json", "progress.json", "attempts.log")
MAX_CHECKPOINT_MB = 50.0  # a parked copy is committed: a DroQ replay buffer of 10^5 transitions is not


@dataclass(frozen=True)
class Parked:
    job: str
    hash: str
    path: Path
    checkpoints: list[str]
    metric_points: int
    train_wall_s: float | None

    def line(self) -> str:
        trained = f", {self.train_wall_s / 60:.0f} min trained" if self.train_wall_s else ""
        return (f"parked {self.job} ({self.hash}) in {self.path}: {', '.join(self.checkpoints)}{trained}, "
                f"{self.metric_points:,} metric points")


def unfinished_jobs(store: ArtifactStore) -> list[str]:
    """Hashes of the job folders with a checkpoint and no result."""
    root = store.root / "jobs"
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir()
                  if d.is_dir() and not (d / RESULT_FILE).exists() and _checkpoint_files(d / CHECKPOINT_DIR))


def park(store: ArtifactStore, job_hash: str, to: Path | None = None) -> Parked:
    """Copy job `job_hash`'s resumable state to <to or artifacts/parked>/HASH (replacing an earlier copy)."""
    src = store.job_dir(job_hash)
    if not src.is_dir():
        known = unfinished_jobs(store)
        raise HilmaUserError(f"{job_hash}: no such job under {store.root / 'jobs'}"
                             + (choices(job_hash, known, "unfinished", "") if known else " (no unfinished jobs)"))
    if (src / RESULT_FILE).exists():
        raise HilmaUserError(f"{job_hash}: completed (its {RESULT_FILE} is there): ship it (`hilma ship`) instead "
                             "of parking it")
    spec = read_json(src / SPEC_FILE)
    if not isinstance(spec, dict):
        raise HilmaUserError(f"{src / SPEC_FILE}: missing or unreadable; the job cannot be parked")
    picked = _resumable_checkpoints(src / CHECKPOINT_DIR)
    if not picked:
        raise HilmaUserError(f"{job_hash}: no readable checkpoint in {src / CHECKPOINT_DIR}: nothing to park")
    for p in picked:
        if p.stat().st_size / 2**20 > MAX_CHECKPOINT_MB:
            raise HilmaUserError(f"{p}: {p.stat().st_size / 2**20:.0f} MB, over the {MAX_CHECKPOINT_MB:.0f} MB a "
                                 "parked checkpoint may have (it is committed); this job cannot be parked")
    dst = (to or parked_root()) / job_hash
    tmp = dst.with_name(f".{job_hash}.parking")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / CHECKPOINT_DIR).mkdir(parents=True)
    for p in picked:  # read and checked above; copied as read, atomically
        atomic_write_bytes(tmp / CHECKPOINT_DIR / p.name, p.read_bytes())
    for name in CARRIED:
        if (src / name).is_file():
            shutil.copy2(src / name, tmp / name)
    history = _metric_history(src, store)
    if history:  # compact: a 10,000-iteration PPO run has ~360,000 points
        atomic_write_bytes(tmp / PARKED_METRICS, json.dumps(history, separators=(",", ":")).encode())
    job = str(spec.get("stage", {}).get("name") or "?") if isinstance(spec.get("stage"), dict) else "?"
    atomic_write_json(tmp / PARKED_FILE, {"job": job, "hash": job_hash, "checkpoints": [p.name for p in picked],
                                          "parked_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                                          "host": socket.gethostname(), "git_commit": _commit()})
    if dst.exists():
        shutil.rmtree(dst)
    tmp.rename(dst)
    progress = read_json(dst / "progress.json")
    wall = progress.get("wall_s") if isinstance(progress, dict) else None
    return Parked(job, job_hash, dst, [p.name for p in picked], sum(len(v) for v in history.values()),
                  float(wall) if isinstance(wall, (int, float)) else None)


def unpark(job_dir: Path, job_hash: str, say) -> bool:
    """Seed a job folder that has no checkpoint from the job's parked copy, if there is one; whether it did."""
    src = parked_root() / job_hash
    record = read_json(src / PARKED_FILE)
    if not isinstance(record, dict) or _checkpoint_files(job_dir / CHECKPOINT_DIR):
        return False
    names = [n for n in record.get("checkpoints", []) if (src / CHECKPOINT_DIR / str(n)).is_file()]
    if not names:
        say(f"{src}: a parked copy without its checkpoints; starting without it")
        return False
    for name in names:
        atomic_write_bytes(job_dir / CHECKPOINT_DIR / name, (src / CHECKPOINT_DIR / name).read_bytes())
    for name in ("progress.json",):
        if (src / name).is_file():
            atomic_write_bytes(job_dir / name, (src / name).read_bytes())
    if (src / PARKED_METRICS).is_file():
        atomic_write_bytes(job_dir / ADOPT_METRICS, (src / PARKED_METRICS).read_bytes())
    say(f"resuming from its parked copy {src} ({', '.join(names)}; parked {record.get('parked_at', '?')} on host "
        f"{record.get('host', '?')} at commit {str(record.get('git_commit', '?'))[:12]})")
    return True


def adopt_parked_metrics(run, job_dir: Path, say) -> None:
    """Give a job's new MLflow run the metric history of its parked copy (once: the file goes after)."""
    path = job_dir / ADOPT_METRICS
    history = read_json(path)
    if isinstance(history, dict):
        points = 0
        for key, series in history.items():
            for step, value in series:
                if value is not None:
                    run.metric(str(key), float(value), int(step))
                    points += 1
        run.adopted_history()
        say(f"its MLflow run {run.run_id} has the parked copy's {points:,} metric points")
    path.unlink(missing_ok=True)


def forget_parked(job_hash: str) -> Path | None:
    """Remove a completed job's parked copy; its path if there was one."""
    path = parked_root() / job_hash
    if not path.is_dir():
        return None
    shutil.rmtree(path)
    return path


def _checkpoint_files(directory: Path) -> list[Path]:
    if not directory.is_dir():
        return []
    return [p for p in directory.iterdir() if p.is_file() and not p.name.startswith(".")
            and not p.name.endswith(PREVIOUS_SUFFIX) and ".corrupt-" not in p.name]


def _resumable_checkpoints(directory: Path) -> list[Path]:
    """The files a resume reads: rsl-rl's newest readable model_N.pt, or each other checkpoint file (a planner's
    planner.pt, a collection's collect.pt) that loads."""
    from hilma.learn.ppo import checkpoints

    rsl = checkpoints(directory)
    for path in rsl:  # newest first
        if _readable(path):
            return [path]
    return [p for p in sorted(_checkpoint_files(directory)) if p not in rsl and _readable(p)]


def _readable(path: Path) -> bool:
    try:
        load_checkpoint(path)
    except HilmaUserError:
        return False
    return True


def _metric_history(job_dir: Path, store: ArtifactStore) -> dict:
    from hilma import tracking

    record = read_json(job_dir / "mlflow_run.json")
    if not isinstance(record, dict) or not record.get("run_id"):
        return {}
    uri = str(record.get("tracking_uri") or tracking.default_tracking_uri(store.root))
    try:
        return tracking.metric_history(uri, str(record["run_id"]))
    except Exception as exc:  # noqa: BLE001 - the checkpoint is what resumes; the curve is a view
        raise HilmaUserError(f"{job_dir}: its MLflow run {record['run_id']} is not readable in {uri} "
                             f"({type(exc).__name__}); not parked, so that the history is not lost") from None


def _commit() -> str:
    from hilma.tracking import git_commit

    return git_commit()
