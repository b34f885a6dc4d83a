"""Ship a completed job as `pretrained:NAME`: weights, resolved spec, hash, reports and a retraining recipe."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from hilma.errors import HilmaUserError
from hilma.run.store import RESULT_FILE, ArtifactStore, pretrained_root
from hilma.storage import atomic_write_bytes, read_json

SHIPPED = ("result.json", "spec.json", "progress.json", "policy", "eval", "checkpoints", "table.md", "table.csv",
           "results.json", "plots", "prior_data.pt")


def ship(job: str, name: str, artifacts: Path, spec_file: str, to: Path | None = None) -> Path:
    """Copy the job (a hash under artifacts/jobs or a job directory) to <to or artifacts/pretrained>/NAME."""
    store = ArtifactStore(artifacts)
    src = Path(job) if Path(job).is_dir() else store.job_dir(job)
    result = read_json(src / RESULT_FILE)
    if not result or result.get("status") != "completed":
        raise HilmaUserError(f"{job}: not a completed job (no completed {RESULT_FILE} in {src})")
    dst = (to or pretrained_root()) / name
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for item in SHIPPED:
        p = src / item
        if p.is_dir():
            shutil.copytree(p, dst / item)
        elif p.exists():
            shutil.copy2(p, dst / item)
    seed = (read_json(src / "spec.json") or {}).get("seed", "?")
    atomic_write_bytes(dst / "REPORT.md", report(result, seed, name, spec_file).encode())
    return dst


def report(result: dict, seed, name: str, spec_file: str) -> str:
    """The shipped policy's card: how it was made, what it costs, what it scores."""
    lines = [f"# pretrained:{name}", "",
             f"- job: `{result['job']}` ({result['kind']}), spec hash `{result['hash']}`",
             f"- retrain: `hilma run {spec_file}` (the runner's cache treats this folder as that job's result)",
             f"- seed: {seed}; code commit: `{result.get('git_commit', 'unknown')}`",
             f"- wall time: {result.get('wall_s', 0):.0f} s for the last attempt"
             + (f", {result['train_wall_s']:.0f} s of training in all" if "train_wall_s" in result else ""),
             f"- samples: {result.get('samples', 0):,}", f"- finished: {result.get('finished_at', '?')}",
             f"- shipped: {time.strftime('%Y-%m-%d')}", ""]
    ev = result.get("eval")
    if ev:
        lines += ["## Evaluation", "", ev.get("summary", ""), ""]
    if result.get("table"):
        lines += ["## Evaluation", "", result["table"], ""]
    return "\n".join(lines)
