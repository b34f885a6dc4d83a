"""A node-local artifacts folder mirrored to an object store (runner profile `artifact_store: {url: s3://...}`).

The store holds the job folders (`jobs/HASH/`), the job leases and shipped jobs (`pretrained/NAME/`); each node
works on copies in a staging folder of its own. A job about to run replaces its staging copy by the store's (its
checkpoints: where it resumes) and pushes every file written through hilma.storage as it is written (a
checkpoint reaches the store before the job goes on), the rest of its folder when it completes and its
`result.json` last: a job is completed in the store once, and only once, everything it made is there. A
completed job another job needs is pulled by hash, without its checkpoints.

Atomicity: a PUT replaces an object whole (a big file goes in parts and appears once all are there), so a
checkpoint cut short by a kill never becomes the store's latest; the one it replaces is copied to
`NAME.prev` first, as hilma.storage.atomic_torch_save keeps it on disk.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from hilma.objstore import Blob, ObjectStore
from hilma.spec.runner import ArtifactStoreSpec
from hilma.storage import PREVIOUS_SUFFIX, observed, previous_path, read_json
from hilma.store import CHECKPOINT_DIR, LEASE_FILE, RESULT_FILE, ArtifactStore

PULLED_FILE = ".pulled.json"  # in a staged job folder: file -> the store's ETag of the copy it holds
STORE_PRETRAINED = "pretrained_store"  # <staging>/pretrained_store/NAME: the store's pretrained/NAME/, pulled
STAGING_DIR = "hilma-staging"  # under the temp dir, where a profile names no staging folder


def _write_local(path: Path, data: bytes) -> None:
    """A staged copy, atomically, without telling hilma.storage's observers (it comes from the store)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _completed(blob: Blob | None) -> bool:
    try:
        raw = json.loads(blob.data) if blob is not None else None
    except ValueError:
        return False
    return isinstance(raw, dict) and raw.get("status") == "completed"


class StoreMirror:
    """The object store behind one staging root (`root`): `root/jobs/HASH/` is a copy of the store's
    `jobs/HASH/`."""

    def __init__(self, objects: ObjectStore, root: Path):
        self.objects = objects
        self.root = Path(root).resolve()
        self._pushed: dict[Path, tuple[int, int]] = {}  # staged file -> (size, mtime) as the store has it
        self._pretrained: dict[str, str] | None = None  # the store's shipped jobs: name -> hash

    @property
    def url(self) -> str:
        return self.objects.url

    def job_url(self, job_hash: str) -> str:
        return self.objects.url_of(f"jobs/{job_hash}")

    def key(self, path: Path) -> str:
        return Path(path).resolve().relative_to(self.root).as_posix()

    def read(self, key: str) -> Blob | None:
        return self.objects.get(key)

    # ---------------------------------------------------------------- completed jobs

    def pull_completed(self, job_hash: str) -> Path | None:
        """The staged folder of a job the store has completed (pulled without its checkpoints; files already
        staged unchanged are not fetched again), or None where the store has no completed result."""
        prefix = f"jobs/{job_hash}/"
        blob = self.objects.get(prefix + RESULT_FILE)
        if not _completed(blob):
            return None
        local = self.root / "jobs" / job_hash
        self._pull(prefix, local, blob)
        return local

    def pretrained(self, job_hash: str) -> tuple[Path, str] | None:
        """(staged folder, name) of a shipped job with this hash in the store's `pretrained/NAME/`, or None."""
        if self._pretrained is None:
            found: dict[str, str] = {}
            for name in self.objects.folders("pretrained/"):
                blob = self.objects.get(f"pretrained/{name}/{RESULT_FILE}")
                if _completed(blob):
                    found[name] = str(json.loads(blob.data).get("hash", ""))
            self._pretrained = found
        for name, h in self._pretrained.items():
            if h == job_hash:
                prefix = f"pretrained/{name}/"
                local = self.root / STORE_PRETRAINED / name
                self._pull(prefix, local, self.objects.get(prefix + RESULT_FILE))
                return local, name
        return None

    def _pull(self, prefix: str, local: Path, result: Blob | None, checkpoints: bool = False) -> None:
        """Copy the store's folder `prefix` into `local`, `result.json` last (a staged folder with one is whole)."""
        manifest = read_json(local / PULLED_FILE)
        manifest = manifest if isinstance(manifest, dict) else {}
        if result is not None and manifest.get(RESULT_FILE) == result.etag and (local / RESULT_FILE).exists():
            return  # staged before, and unchanged since
        for obj in self.objects.list(prefix):
            rel = obj.key[len(prefix):]
            if rel in (RESULT_FILE, LEASE_FILE, PULLED_FILE) or (not checkpoints and
                                                                  rel.startswith(CHECKPOINT_DIR + "/")):
                continue
            dst = local / rel
            if manifest.get(rel) == obj.etag and dst.exists():
                continue
            etag = self.objects.download(obj.key, dst)
            if etag is not None:
                manifest[rel] = etag
                self._pushed[dst] = _stat(dst)
        if result is not None:
            _write_local(local / RESULT_FILE, result.data)
            manifest[RESULT_FILE] = result.etag
        _write_local(local / PULLED_FILE, json.dumps(manifest, indent=1, sort_keys=True).encode())

    # ---------------------------------------------------------------- a running job

    def pull_job(self, job_hash: str) -> Path:
        """Replace the staged copy of a job about to run by the store's folder, checkpoints and all (what an
        earlier attempt on any node left: where this one resumes). The store is the truth: a staged file it does
        not have goes."""
        local = self.root / "jobs" / job_hash
        if local.exists():
            shutil.rmtree(local)
        local.mkdir(parents=True)
        self._pull(f"jobs/{job_hash}/", local, None, checkpoints=True)
        return local

    def push(self, path: Path) -> None:
        """One staged file to the store. Where hilma.storage kept the file it replaced (`NAME.prev`), the store's
        current object becomes `NAME.prev` first."""
        path = Path(path).resolve()
        key = self.key(path)
        if previous_path(path).exists():
            self.objects.copy(key, key + PREVIOUS_SUFFIX)
        self.objects.upload(path, key)
        self._pushed[path] = _stat(path)

    def push_job(self, job_hash: str) -> None:
        """A completed job's folder: every staged file the store does not have as it is, then `result.json`."""
        local = self.root / "jobs" / job_hash
        manifest: dict[str, str] = {}
        files = sorted(p for p in local.rglob("*") if p.is_file())
        for path in files:
            if path.name.startswith(".") or path.name.endswith(PREVIOUS_SUFFIX) or path.name == RESULT_FILE:
                continue  # temporary and bookkeeping files; `.prev` copies are made in the store; the result last
            if self._pushed.get(path) != _stat(path):
                self.push(path)
        result = local / RESULT_FILE
        etag = self.objects.upload(result, f"jobs/{job_hash}/{RESULT_FILE}")
        for obj in self.objects.list(f"jobs/{job_hash}/"):
            manifest[obj.key[len(f"jobs/{job_hash}/"):]] = obj.etag
        manifest[RESULT_FILE] = etag  # staged as the store has it: pulling it on this node moves nothing
        _write_local(local / PULLED_FILE, json.dumps(manifest, indent=1, sort_keys=True).encode())

    def push_text(self, path: Path) -> None:
        """A log a job appends to (attempts.log, error.log): the store gets its whole text now."""
        if Path(path).exists():
            self.push(path)

    @contextlib.contextmanager
    def syncing(self, job_hash: str):
        """While the block runs, each file of the job written, removed or renamed through hilma.storage is so in
        the store too, before the write returns; its result.json waits for push_job."""
        local = (self.root / "jobs" / job_hash).resolve()

        def observer(event: str, path: Path, new: Path | None) -> None:
            path = path.resolve()
            if local not in path.parents:
                return
            if event == "written":
                if path != local / RESULT_FILE:
                    self.push(path)
            elif event == "removed":
                self.objects.delete(self.key(path))
                self._pushed.pop(path, None)
            elif event == "renamed" and new is not None and new.is_file():
                new = new.resolve()
                self.objects.copy(self.key(path), self.key(new))
                self.objects.delete(self.key(path))
                self._pushed[new] = _stat(new)

        with observed(observer):
            yield

    # ---------------------------------------------------------------- what the driver asks

    def latest_checkpoint(self, job_hash: str) -> tuple[str, float] | None:
        """(name, seconds since written) of the job's newest checkpoint in the store."""
        found = [o for o in self.objects.list(f"jobs/{job_hash}/{CHECKPOINT_DIR}/")
                 if not o.key.rsplit("/", 1)[-1].startswith(".")]
        if not found:
            return None
        newest = max(found, key=lambda o: o.modified)
        return newest.key.rsplit("/", 1)[-1], time.time() - newest.modified

    def set_aside(self, job_hash: str, tag: str) -> str | None:
        """Move the store's `jobs/HASH/` to `jobs/HASH.TAG-TIME/` (its lease stays); that folder's URL, or None
        where there was nothing to move."""
        prefix = f"jobs/{job_hash}/"
        objs = [o for o in self.objects.list(prefix) if o.key != prefix + LEASE_FILE]
        if not objs:
            return None
        stem = f"jobs/{job_hash}.{tag}-{time.strftime('%Y%m%dT%H%M%S')}"
        dst, n = stem, 1
        while self.objects.list(dst + "/"):
            n += 1
            dst = f"{stem}-{n}"
        for o in objs:
            self.objects.copy(o.key, dst + "/" + o.key[len(prefix):])
        for o in objs:
            self.objects.delete(o.key)
        return self.objects.url_of(dst)

    def set_aside_unreadable_result(self, job_hash: str) -> str | None:
        """Rename a result.json in the store that is not a JSON object to `result.json.corrupt-TIME`: the job
        counts as not completed and runs again. Its new URL, or None where the result is readable or absent."""
        key = f"jobs/{job_hash}/{RESULT_FILE}"
        blob = self.objects.get(key)
        if blob is None:
            return None
        try:
            if isinstance(json.loads(blob.data), dict):
                return None
        except ValueError:
            pass
        dst = f"{key}.corrupt-{time.strftime('%Y%m%dT%H%M%S')}"
        self.objects.copy(key, dst)
        self.objects.delete(key)
        return self.objects.url_of(dst)


def _stat(path: Path) -> tuple[int, int]:
    st = Path(path).stat()
    return st.st_size, st.st_mtime_ns


def staging_root(spec: ArtifactStoreSpec) -> Path:
    """This node's staging folder: `<staging>/<Ray node id>` in a Ray worker. Several Ray nodes may share a
    machine and its temp dir: each stages in a folder of its own, so that nothing passes between nodes but
    through the store."""
    base = Path(spec.staging).expanduser() if spec.staging else Path(tempfile.gettempdir()) / STAGING_DIR
    node = "local"
    try:
        import ray

        if ray.is_initialized():
            node = ray.get_runtime_context().get_node_id()[:16]
    except Exception:  # noqa: BLE001 - outside Ray (a job run inline): one folder
        pass
    return base / node


def open_store(spec: ArtifactStoreSpec | None, root: Path | str) -> ArtifactStore:
    """The artifact store a profile names, staged in `root` (an object store), or the folder it names (a shared
    path), or `root` itself (no artifact_store: today's --artifacts folder)."""
    if spec is None:
        return ArtifactStore(root)
    if not spec.is_object_store:
        return ArtifactStore(Path(spec.url).expanduser())
    return ArtifactStore(root, StoreMirror(ObjectStore(spec), Path(root)))
