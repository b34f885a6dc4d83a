"""The artifacts root: job directories named by spec hash, their typed specs and results, shipped pretrained jobs.

It sits below both `eval/` and `run/`: evaluations find policies here, jobs write here.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, ValidationError

from hilma.errors import HilmaUserError, choices, did_you_mean
from hilma.spec.catalog import PROJECT_ROOT
from hilma.spec.job import JobSpec
from hilma.storage import atomic_write_json, read_json, set_aside

if TYPE_CHECKING:
    from hilma.mirror import StoreMirror

PRETRAINED_ROOT = PROJECT_ROOT / "artifacts" / "pretrained"  # shipped policies, committed with the code
PARKED_ROOT = PROJECT_ROOT / "artifacts" / "parked"  # unfinished jobs' resumable state, committed (hilma/run/park.py)
RESULT_FILE = "result.json"
SPEC_FILE = "spec.json"
CHECKPOINT_DIR = "checkpoints"
LEASE_FILE = "lease.json"  # the job's one-writer lease (hilma/run/lease.py), in its folder
PRETRAINED_PREFIX = "pretrained:"


class JobResult(BaseModel):
    """A completed job's result.json. The fields every kind writes and the ones other jobs read are typed; a
    kind's own report fields (metrics, tables, evaluation rows) travel as extra fields."""

    model_config = ConfigDict(extra="allow")

    job: str
    kind: str
    hash: str
    status: str
    summary: str = ""
    artifacts: list[str] = []
    wall_s: float | None = None
    git_commit: str | None = None
    finished_at: str | None = None
    mlflow_run_id: str | None = None
    samples: int | None = None
    train_wall_s: float | None = None
    policy: Any = None  # controller: {format: file}; planner: the actor file
    controller_hash: str | None = None  # planner jobs: the frozen controller they were trained over
    domain: str | None = None
    table: str | None = None  # evaluate jobs
    # Set when read from a store, never written: where the job lives (a local folder; in an object store, `url`
    # and the staged copy in `dir`).
    dir: str | None = None
    pretrained: str | None = None
    url: str | None = None
    # Set when a --policy REF names one of the job's checkpoints, never written: the file an evaluation loads the
    # policy from instead of the job's exported one (hilma.eval.policy_ref.resolve_planner_ref).
    checkpoint: Path | None = None

    @property
    def path(self) -> Path:
        assert self.dir is not None, "a result read from a store knows its folder"
        return Path(self.dir)

    def extra(self, name: str, default: Any = None) -> Any:
        """A kind-specific field (a report's own data)."""
        return (self.model_extra or {}).get(name, default)

    def dump(self) -> dict[str, Any]:
        return self.model_dump(mode="json", exclude={"dir", "pretrained", "url", "checkpoint"}, exclude_none=False)

    @property
    def where(self) -> str:
        """Where it lives, as a line says it: `pretrained:NAME`, its URL in an object store, or its folder."""
        return f"pretrained:{self.pretrained}" if self.pretrained else (self.url or str(self.dir))


def read_result(job_dir: Path) -> JobResult | None:
    """The completed result in `job_dir`, or None (missing, unreadable, or not completed)."""
    raw = read_json(Path(job_dir) / RESULT_FILE)
    if not isinstance(raw, dict) or raw.get("status") != "completed":
        return None
    try:
        res = JobResult.model_validate(raw)
    except ValidationError:
        return None
    return res.model_copy(update={"dir": str(job_dir)})


def read_job_spec(job_dir: Path, ref: str | None = None) -> JobSpec:
    """The typed spec.json of a job folder, or a one-line HilmaUserError naming the file."""
    path = Path(job_dir) / SPEC_FILE
    raw = read_json(path)
    if not isinstance(raw, dict):
        state = "unreadable" if path.exists() else "missing"
        raise HilmaUserError(f"{ref or job_dir}: {path} {state} (not a hilma job folder)")
    try:
        return JobSpec.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise HilmaUserError(f"{ref or job_dir}: {path}: {where}: {first['msg']} (written by another hilma version?)") \
            from None


class ArtifactStore:
    """`<root>/jobs/<hash>/` per job (shared across experiments), `<root>/experiments/<name>/` per run.

    With a `mirror` (an object store, hilma/mirror.py) the store's job folders are the truth and `root` is this
    node's staging copy: results are read from the store (and their folders pulled), a running job's files
    pushed to it."""

    def __init__(self, root: Path | str, mirror: "StoreMirror | None" = None):
        self.root = Path(root)
        self.mirror = mirror

    @property
    def url(self) -> str:
        """What names this store (tags, lines): the object store's URL, or the root folder."""
        return self.mirror.url if self.mirror is not None else str(self.root.resolve())

    def job_url(self, job_hash: str) -> str:
        return self.mirror.job_url(job_hash) if self.mirror is not None else str(self.job_dir(job_hash).resolve())

    def job_dir(self, job_hash: str) -> Path:
        return self.root / "jobs" / job_hash

    def experiment_dir(self, name: str) -> Path:
        return self.root / "experiments" / name

    def completed(self, job_hash: str) -> JobResult | None:
        """The job's own completed result (no shipped job stands in): in its folder, or, with a mirror, in the
        object store (its folder pulled)."""
        if self.mirror is None:
            return read_result(self.job_dir(job_hash))
        local = self.mirror.pull_completed(job_hash)
        res = read_result(local) if local is not None else None
        return None if res is None else res.model_copy(update={"url": self.mirror.job_url(job_hash)})

    def result(self, job_hash: str) -> JobResult | None:
        """A completed result for this hash: in this root (with a mirror: in the object store, its folder pulled
        into this root), or a shipped pretrained job with that hash (the object store's `pretrained/`, then the
        shipped folders)."""
        res = self.completed(job_hash)
        if res is not None:
            return res
        if self.mirror is not None:
            shipped = self.mirror.pretrained(job_hash)
            res = read_result(shipped[0]) if shipped is not None else None
            if res is not None:
                return res.model_copy(update={"pretrained": shipped[1]})
        for pre in pretrained_dirs():
            res = read_result(pre)
            if res is not None and res.hash == job_hash:
                return res.model_copy(update={"pretrained": pre.name})
        return None

    def resolve(self, ref: str) -> tuple[Path, Path | None]:
        """(job folder, checkpoint file or None) that a policy REF names: `pretrained:NAME`, a job folder (or its
        policy/ folder), a job hash under this root, or a checkpoint file inside a job's checkpoints/.
        Every failure is a one-line HilmaUserError naming the REF."""
        if ref.startswith(PRETRAINED_PREFIX):
            return pretrained_dir(ref[len(PRETRAINED_PREFIX):]), None
        path = Path(ref).expanduser()
        if not path.exists() and self.job_dir(ref).is_dir():
            path = self.job_dir(ref)  # a bare job hash
        if not path.exists():
            raise HilmaUserError(self._missing(ref))
        if path.is_file():
            if path.parent.name != CHECKPOINT_DIR:
                raise HilmaUserError(f"{ref}: a checkpoint file must lie in a job directory's {CHECKPOINT_DIR}/ "
                                     "folder")
            return path.parent.parent, path
        if path.name == "policy" and (path.parent / SPEC_FILE).exists():
            path = path.parent  # <job>/policy given: the job is one level up
        return path, None

    def _missing(self, ref: str) -> str:
        """Why a REF that names nothing here names nothing: a missing file, or an unknown name or hash."""
        expected = (f"a --policy is pretrained:NAME, a job directory, a job hash under {self.root}/jobs, or a "
                    "checkpoint file")
        pretrained = [p.name for p in pretrained_dirs()]
        if "/" in ref or "\\" in ref or Path(ref).suffix or ref.startswith((".", "~")):
            return f"{ref}: no such file or directory ({expected})"
        hashes = sorted(p.name for p in (self.root / "jobs").glob("*") if p.is_dir()) \
            if (self.root / "jobs").is_dir() else []
        if ref in pretrained:
            return f"{ref}: no such file, directory or job hash; did you mean pretrained:{ref}?"
        hint = did_you_mean(ref, pretrained, PRETRAINED_PREFIX) or did_you_mean(ref, hashes)
        return f"{ref}: no such file, directory or job hash ({expected}){hint}"

    def status(self, job_hash: str) -> str:
        res = self.result(job_hash)
        if res is not None:
            return "pretrained" if res.pretrained else "completed"
        if self.latest_checkpoint(job_hash) is not None:
            return "partial (checkpoint)"
        parked = read_json(parked_root() / job_hash / "parked.json")  # hilma/run/park.py
        if isinstance(parked, dict):
            return f"parked ({', '.join(map(str, parked.get('checkpoints', [])))}; a run resumes from it)"
        return "pending"

    def set_aside(self, job_hash: str) -> Path | str | None:
        """Move a completed job's folder to `<hash>.replaced-<time>` so that a rerun starts from scratch
        (its checkpoints would otherwise resume it at its last step); None if there is no completed job here.
        With a mirror the store's folder moves (its URL is returned) and the staged copy goes."""
        src = self.job_dir(job_hash)
        if self.mirror is not None:
            if self.mirror.pull_completed(job_hash) is None:
                return None
            moved = self.mirror.set_aside(job_hash, "replaced")
            shutil.rmtree(src, ignore_errors=True)
            return moved
        if read_result(src) is None:
            return None  # nothing, or a killed job: its checkpoints are what a rerun resumes from
        return set_aside(src, "replaced")  # two reruns within one second keep both folders

    def set_aside_unreadable_result(self, job_hash: str) -> Path | str | None:
        """Rename a result.json that is not a JSON object (damaged after its atomic write: a full disk, a copy
        cut short) to `result.json.corrupt-<time>`: the job then counts as not completed and runs again,
        resuming from its checkpoints. None if the result is readable or absent. With a mirror, the store's."""
        if self.mirror is not None:
            return self.mirror.set_aside_unreadable_result(job_hash)
        path = self.job_dir(job_hash) / RESULT_FILE
        if not path.is_file() or isinstance(read_json(path), dict):
            return None
        return set_aside(path, "corrupt")

    def write_result(self, result: JobResult) -> None:
        """The job's result.json; with a mirror, its whole folder goes to the store, result.json last."""
        atomic_write_json(self.job_dir(result.hash) / RESULT_FILE, result.dump())
        if self.mirror is not None:
            self.mirror.push_job(result.hash)

    # ---------------------------------------------------------------- with a mirror: what moves between nodes

    def fetch(self, result: JobResult) -> JobResult:
        """An input's result with its folder on this node: with a mirror, looked up by hash in the store and
        pulled (a folder on another node means nothing here); without one, as it is."""
        if self.mirror is None:
            return result
        found = self.result(result.hash)
        if found is None:
            raise HilmaUserError(f"input {result.job} ({result.hash}): not completed in the artifact store "
                                 f"{self.url}")
        return found

    def stage_job(self, job_hash: str) -> None:
        """Before a job runs: its folder as the store has it (with a mirror; without one the folder is the
        store)."""
        if self.mirror is not None:
            self.mirror.pull_job(job_hash)

    def push_file(self, path: Path) -> None:
        """A file a job appended to (attempts.log, error.log) to the store now (with a mirror)."""
        if self.mirror is not None:
            self.mirror.push_text(path)

    def syncing(self, job_hash: str):
        """While the block runs, the job's writes through hilma.storage reach the store as they happen."""
        return self.mirror.syncing(job_hash) if self.mirror is not None else contextlib.nullcontext()

    def read_job_file(self, job_hash: str, name: str) -> str | None:
        """The text of a file in a job's folder (the store's, with a mirror), or None."""
        if self.mirror is not None:
            blob = self.mirror.read(f"jobs/{job_hash}/{name}")
            return None if blob is None else blob.data.decode(errors="replace")
        try:
            return (self.job_dir(job_hash) / name).read_text(errors="replace")
        except OSError:
            return None

    def latest_checkpoint(self, job_hash: str) -> tuple[str, float] | None:
        """(name, seconds since written) of a job's newest checkpoint, or None."""
        if self.mirror is not None:
            return self.mirror.latest_checkpoint(job_hash)
        import time

        ckpt = self.job_dir(job_hash) / CHECKPOINT_DIR
        files = [p for p in ckpt.iterdir() if p.is_file() and not p.name.startswith(".")] if ckpt.is_dir() else []
        if not files:
            return None
        latest = max(files, key=lambda p: p.stat().st_mtime)
        return latest.name, time.time() - latest.stat().st_mtime


def pretrained_root() -> Path:
    """Where pretrained:NAME lives; HILMA_PRETRAINED_ROOT moves it (tests, private model zoos)."""
    return Path(os.environ.get("HILMA_PRETRAINED_ROOT", PRETRAINED_ROOT))


def parked_root() -> Path:
    """Where `hilma park` puts unfinished jobs; HILMA_PARKED_ROOT moves it (tests)."""
    return Path(os.environ.get("HILMA_PARKED_ROOT", PARKED_ROOT))


def pretrained_dirs() -> list[Path]:
    root = pretrained_root()
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / RESULT_FILE).exists())


def pretrained_dir(name: str) -> Path:
    path = pretrained_root() / name
    if not (path / RESULT_FILE).exists():
        known = [p.name for p in pretrained_dirs()]
        raise HilmaUserError(f"pretrained:{name}: no such pretrained policy"
                             + (choices(name, known, "shipped", PRETRAINED_PREFIX) if known else
                                f" (none shipped under {pretrained_root()})"))
    return path
