"""The artifacts root: job directories named by spec hash, their results, and shipped pretrained jobs."""

from __future__ import annotations

import os
from pathlib import Path

from hilma.errors import HilmaUserError
from hilma.spec.catalog import PROJECT_ROOT
from hilma.storage import atomic_write_json, read_json, set_aside

PRETRAINED_ROOT = PROJECT_ROOT / "artifacts" / "pretrained"  # shipped policies, committed with the code
RESULT_FILE = "result.json"
CHECKPOINT_DIR = "checkpoints"


class ArtifactStore:
    """`<root>/jobs/<hash>/` per job (shared across experiments), `<root>/experiments/<name>/` per run."""

    def __init__(self, root: Path | str):
        self.root = Path(root)

    def job_dir(self, job_hash: str) -> Path:
        return self.root / "jobs" / job_hash

    def experiment_dir(self, name: str) -> Path:
        return self.root / "experiments" / name

    def result(self, job_hash: str) -> dict | None:
        """A completed result for this hash: in this root, or a shipped pretrained job with that hash."""
        res = read_json(self.job_dir(job_hash) / RESULT_FILE)
        if isinstance(res, dict) and res.get("status") == "completed":
            res["dir"] = str(self.job_dir(job_hash))
            return res
        for pre in pretrained_dirs():
            res = read_json(pre / RESULT_FILE)
            if isinstance(res, dict) and res.get("hash") == job_hash and res.get("status") == "completed":
                res["dir"] = str(pre)
                res["pretrained"] = pre.name
                return res
        return None

    def status(self, job_hash: str) -> str:
        res = self.result(job_hash)
        if res is not None:
            return "pretrained" if res.get("pretrained") else "completed"
        ckpt = self.job_dir(job_hash) / CHECKPOINT_DIR
        if ckpt.is_dir() and any(ckpt.iterdir()):
            return "partial (checkpoint)"
        return "pending"

    def set_aside(self, job_hash: str) -> Path | None:
        """Move a completed job's folder to `<hash>.replaced-<time>` so that a rerun starts from scratch
        (its checkpoints would otherwise resume it at its last step); None if there is no completed job here."""
        src = self.job_dir(job_hash)
        res = read_json(src / RESULT_FILE)
        if not isinstance(res, dict) or res.get("status") != "completed":
            return None  # nothing, or a killed job: its checkpoints are what a rerun resumes from
        return set_aside(src, "replaced")  # two reruns within one second keep both folders

    def set_aside_unreadable_result(self, job_hash: str) -> Path | None:
        """Rename a result.json that is not a JSON object (damaged after its atomic write: a full disk, a copy
        cut short) to `result.json.corrupt-<time>`: the job then counts as not completed and runs again,
        resuming from its checkpoints. None if the result is readable or absent."""
        path = self.job_dir(job_hash) / RESULT_FILE
        if not path.is_file() or isinstance(read_json(path), dict):
            return None
        return set_aside(path, "corrupt")

    def write_result(self, job_hash: str, result: dict) -> None:
        atomic_write_json(self.job_dir(job_hash) / RESULT_FILE, result)


def pretrained_root() -> Path:
    """Where pretrained:NAME lives; HILMA_PRETRAINED_ROOT moves it (tests, private model zoos)."""
    return Path(os.environ.get("HILMA_PRETRAINED_ROOT", PRETRAINED_ROOT))


def pretrained_dirs() -> list[Path]:
    root = pretrained_root()
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / RESULT_FILE).exists())


def pretrained_dir(name: str) -> Path:
    path = pretrained_root() / name
    if not (path / RESULT_FILE).exists():
        known = ", ".join(p.name for p in pretrained_dirs()) or "none shipped yet"
        raise HilmaUserError(f"pretrained:{name}: no such pretrained policy (known: {known})")
    return path
