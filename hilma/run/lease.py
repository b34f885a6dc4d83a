"""One writer per job: a lease in the job's folder (`<artifacts>/jobs/<hash>/lease.json`).

A lease record names its holder (host, boot id, pid namespace, pid, the pid's start time, a lease id) and
its expiry; the holder renews it from a daemon thread while the job runs (`Heartbeat`) and removes it when the
job ends. Another process that needs the job waits while the holder lives, then uses the holder's result or
takes the lease over. A holder is dead when its lease expired, or, on this machine, when its pid is gone (or is
another process now: its start time differs).

The record lives behind `LeaseStore` (read / create if absent / replace if unchanged / delete if unchanged):
`FileLeaseStore` is the local (and NFS) one, `ObjectLeaseStore` the object store's (hilma/objstore.py), where
create is a PUT with If-None-Match: * (only one of racing creators gets it), and replace and delete are a PUT
and a DELETE with If-Match: the ETag read (they fail where anyone wrote the lease since). [choice] These plain
conditional requests rather than a scheme over unconditional ones (a generation counter in the key): S3 has
them, applying each atomically, and before a run hilma tries them on the store it is given (ObjectStore.check),
so a store that ignores them is one line, never two writers. (moto 5.2 honours them but checks and writes in two
steps: the tests serialize its requests, tests/s3_server.py.)
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Protocol

from hilma.store import LEASE_FILE, ArtifactStore

if TYPE_CHECKING:
    from hilma.objstore import ObjectStore
# The holder renews every HEARTBEAT_S; a lease not renewed for EXPIRY_S is dead. 6 renewals per expiry: a
# holder stalled by a slow disk, a big checkpoint write or a locked sqlite store for up to ~50 s keeps its
# lease, and a waiter on another machine (which cannot look at the holder's pid) takes over a dead holder's
# job within a minute. Clocks of the machines sharing an artifacts folder must agree to well under EXPIRY_S.
# A dead holder on the same machine is seen at once (its pid is gone).
HEARTBEAT_S = 10.0
EXPIRY_S = 60.0
WAIT_POLL_S = 2.0  # how often a waiter reads the lease
WAIT_REPORT_S = 30.0  # how often a waiter says it is still waiting


# ---------------------------------------------------------------- this process


def _read(path: str) -> str:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return ""


def _pid_namespace() -> str:
    try:
        return os.readlink("/proc/self/ns/pid")
    except OSError:
        return ""


def _process_start(pid: int) -> float | None:
    import psutil

    try:
        p = psutil.Process(pid)
        if p.status() == psutil.STATUS_ZOMBIE:  # killed, not yet reaped: dead
            return None
        return p.create_time()
    except psutil.NoSuchProcess:
        return None
    except psutil.AccessDenied:  # exists, another user's: alive, start unknown
        return -1.0


def this_machine() -> dict[str, str]:
    """What identifies this machine for pid checks: host name, boot id (a reboot or another machine with the same
    host name differs) and pid namespace (a container on the same host with the same host name differs)."""
    return {"host": socket.gethostname(), "boot_id": _read("/proc/sys/kernel/random/boot_id"),
            "pid_ns": _pid_namespace()}


def pid_alive(pid: int, started: float | None) -> bool:
    """Whether process `pid` on this machine still runs and is the one that started at `started` (a pid reused by
    a later process is not)."""
    now_started = _process_start(pid)
    if now_started is None:
        return False
    if now_started < 0 or started is None:
        return True
    return abs(now_started - started) < 1.0


# ---------------------------------------------------------------- the holder


@dataclass(frozen=True)
class Holder:
    """A lease record as read."""

    lease_id: str
    host: str
    pid: int
    pid_started: float | None
    expires_at: float
    acquired_at: float = 0.0
    renewed_at: float = 0.0
    boot_id: str = ""
    pid_ns: str = ""
    what: str = ""

    @classmethod
    def from_record(cls, record: dict[str, Any], written_at: float) -> "Holder":
        """A record that is not one (damaged, another version's) counts as held by an unknown process until
        EXPIRY_S after it was written."""
        try:
            return cls(lease_id=str(record["lease_id"]), host=str(record["host"]), pid=int(record["pid"]),
                       pid_started=None if record.get("pid_started") is None else float(record["pid_started"]),
                       expires_at=float(record["expires_at"]), acquired_at=float(record.get("acquired_at", 0)),
                       renewed_at=float(record.get("renewed_at", 0)), boot_id=str(record.get("boot_id", "")),
                       pid_ns=str(record.get("pid_ns", "")), what=str(record.get("what", "")))
        except (KeyError, TypeError, ValueError):
            return cls(lease_id="?", host="?", pid=-1, pid_started=None, expires_at=written_at + EXPIRY_S)

    def on_this_machine(self) -> bool:
        me = this_machine()
        return (self.host == me["host"] and self.boot_id == me["boot_id"] and self.pid_ns == me["pid_ns"]
                and bool(me["boot_id"]))

    def dead_because(self, now: float | None = None) -> str | None:
        """Why this holder is dead ("lease expired ...", "pid ... gone"), or None while it lives."""
        now = time.time() if now is None else now
        if now > self.expires_at:
            return f"its lease expired {now - self.expires_at:.0f} s ago"
        if self.on_this_machine() and not pid_alive(self.pid, self.pid_started):
            gone = _process_start(self.pid) is None
            return f"pid {self.pid} is gone" if gone else f"pid {self.pid} is another process now"
        return None

    def alive(self) -> bool:
        return self.dead_because() is None

    def describe(self) -> str:
        return f"host {self.host} pid {self.pid}"


# ---------------------------------------------------------------- where the record lives


@dataclass(frozen=True)
class LeaseState:
    record: dict[str, Any]  # {} if unreadable
    version: str  # what replace/delete compare against (the file's text; an ETag in an object store)
    written_at: float


class LeaseStore(Protocol):
    def read(self) -> LeaseState | None: ...

    def create(self, record: dict[str, Any]) -> str | None:
        """Write `record` if there is no lease: its version; None if there is one."""

    def replace(self, record: dict[str, Any], version: str) -> str | None:
        """Overwrite the lease with `record` if it is still `version`: the new version; None if it is not."""

    def delete(self, version: str) -> bool:
        """Remove the lease if it is still `version`; False if it is not (or is gone)."""


class FileLeaseStore:
    """A lease as one JSON file. create: the complete record is written to a temporary file and hard-linked to
    the name, which fails if the name exists (atomic, also on NFS; never a half-written lease). delete (a
    takeover, a release): the file is renamed aside (one renamer wins), checked, and unlinked, or linked back if
    it changed meanwhile. replace (a renewal, only by the holder): checked, then written with a rename, never
    leaving the name absent; it races only with a takeover of the same lease, i.e. a lease that expired while
    its holder was still alive (stalled for longer than EXPIRY_S): the loser sees a foreign record at its next
    renewal."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def _tmp(self, text: str) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex}.tmp")
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        return tmp

    def read(self) -> LeaseState | None:
        try:
            text = self.path.read_text(errors="replace")
            written_at = self.path.stat().st_mtime
        except FileNotFoundError:
            return None
        try:
            record = json.loads(text)
        except ValueError:
            record = {}
        return LeaseState(record if isinstance(record, dict) else {}, text, written_at)

    def create(self, record: dict[str, Any]) -> str | None:
        text = _dump(record)
        tmp = self._tmp(text)
        try:
            os.link(tmp, self.path)
            return text
        except FileExistsError:
            return None
        finally:
            tmp.unlink(missing_ok=True)

    def replace(self, record: dict[str, Any], version: str) -> str | None:
        cur = self.read()
        if cur is None or cur.version != version:
            return None
        text = _dump(record)
        os.replace(self._tmp(text), self.path)
        return text

    def delete(self, version: str) -> bool:
        aside = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex}.gone")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return False
        try:
            if aside.read_text(errors="replace") == version:
                return True
            try:  # another process's lease, written after we read ours: put it back
                os.link(aside, self.path)
            except FileExistsError:
                pass
            return False
        finally:
            aside.unlink(missing_ok=True)


def _dump(record: dict[str, Any]) -> str:
    return json.dumps(record, indent=2, sort_keys=True) + "\n"


class ObjectLeaseStore:
    """A lease as one object (`jobs/HASH/lease.json` in the store), its ETag the version: create, replace and
    delete are conditional requests (see the module's note); `written_at` is the store's clock."""

    def __init__(self, objects: "ObjectStore", key: str):
        self.objects, self.key = objects, key

    def read(self) -> LeaseState | None:
        blob = self.objects.get(self.key)
        if blob is None:
            return None
        try:
            record = json.loads(blob.data)
        except ValueError:
            record = {}
        return LeaseState(record if isinstance(record, dict) else {}, blob.etag, blob.modified)

    def create(self, record: dict[str, Any]) -> str | None:
        return self.objects.put(self.key, _dump(record).encode(), if_none_match=True)

    def replace(self, record: dict[str, Any], version: str) -> str | None:
        return self.objects.put(self.key, _dump(record).encode(), if_match=version)

    def delete(self, version: str) -> bool:
        return self.objects.delete(self.key, if_match=version)


def lease_store(store: ArtifactStore, key: str) -> LeaseStore:
    """Where the lease `key` (relative to the artifacts root: `jobs/HASH/lease.json`) lives: in the object store
    behind `store` (every node sees the one record), else a file under its root."""
    if store.mirror is not None:
        return ObjectLeaseStore(store.mirror.objects, key)
    return FileLeaseStore(store.root / key)


def job_lease_key(job_hash: str) -> str:
    return f"jobs/{job_hash}/{LEASE_FILE}"


# ---------------------------------------------------------------- the lease


@dataclass
class Attempt:
    acquired: bool
    holder: Holder | None  # not acquired: the live holder; acquired: the dead holder taken over (or None)
    dead_because: str | None = None  # acquired by a takeover: why the previous holder counted as dead
    waited_on: Holder | None = None  # acquire_waiting: the live holder it waited for, if any
    waited_s: float = 0.0


@dataclass
class Lease:
    """acquire / renew / release / holder over a LeaseStore."""

    store: LeaseStore
    what: str = ""
    expiry_s: float = EXPIRY_S
    lease_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    _version: str | None = None

    @classmethod
    def for_job(cls, job_dir: Path, what: str = "") -> "Lease":
        return cls(FileLeaseStore(Path(job_dir) / LEASE_FILE), what)

    @classmethod
    def for_store_job(cls, store: ArtifactStore, job_hash: str, what: str = "") -> "Lease":
        """The job's lease where its folder's truth is: the object store behind `store`, or its folder."""
        return cls(lease_store(store, job_lease_key(job_hash)), what)

    @property
    def held(self) -> bool:
        return self._version is not None

    def _record(self, acquired_at: float | None = None) -> dict[str, Any]:
        import psutil

        now = time.time()
        return {**this_machine(), "lease_id": self.lease_id, "pid": os.getpid(),
                "pid_started": psutil.Process().create_time(), "acquired_at": acquired_at or now,
                "renewed_at": now, "expires_at": now + self.expiry_s, "heartbeat_s": HEARTBEAT_S,
                "expiry_s": self.expiry_s, "what": self.what}

    def holder(self) -> Holder | None:
        state = self.store.read()
        return None if state is None else Holder.from_record(state.record, state.written_at)

    def acquire(self) -> Attempt:
        """Take the lease if it is free, or held by a dead holder (expired; or on this machine, its pid gone).
        Never waits: not acquired, the Attempt names the live holder."""
        taken_from: tuple[Holder, str] | None = None
        for _ in range(5):  # each round loses only to another acquirer that just won
            state = self.store.read()
            if state is None:
                version = self.store.create(self._record())
                if version is not None:
                    self._version = version
                    return Attempt(True, *(taken_from or (None, None)))
                continue
            holder = Holder.from_record(state.record, state.written_at)
            why = holder.dead_because()
            if why is None:
                return Attempt(False, holder)
            if self.store.delete(state.version):
                taken_from = (holder, why)
        holder = self.holder()
        return Attempt(False, holder or Holder("?", "?", -1, None, time.time() + self.expiry_s))

    def renew(self) -> bool:
        """Extend the lease; False if it is no longer this one's (taken over after it expired)."""
        if self._version is None:
            return False
        state = self.store.read()
        if state is None or state.version != self._version:
            self._version = None
            return False
        version = self.store.replace(self._record(acquired_at=state.record.get("acquired_at")), self._version)
        if version is None:
            self._version = None
            return False
        self._version = version
        return True

    def release(self) -> None:
        if self._version is not None:
            self.store.delete(self._version)
            self._version = None


class Heartbeat:
    """Renews a held lease every HEARTBEAT_S from a daemon thread; `lost` once the lease was taken over."""

    def __init__(self, lease: Lease, say: Callable[[str], None] = print, every_s: float = HEARTBEAT_S):
        self.lease, self.say, self.every_s = lease, say, every_s
        self.lost = False
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name="hilma-lease-heartbeat", daemon=True)

    def __enter__(self) -> "Heartbeat":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _loop(self) -> None:
        while not self._stop.wait(self.every_s):
            self.renew()

    def renew(self) -> bool:
        with self._lock:
            if self.lost:
                return False
            try:
                ok = self.lease.renew()
            except OSError as exc:  # a transient storage error: the lease lives on until it expires
                self.say(f"lease renewal failed ({type(exc).__name__}: {exc}); retrying in {self.every_s:.0f} s")
                return True
            if not ok:
                self.lost = True
                holder = self.lease.holder()
                by = f" by {holder.describe()}" if holder is not None else ""
                self.say(f"lease lost: taken over{by} after it expired (this process stalled for over "
                         f"{EXPIRY_S:.0f} s)")
            return ok

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)


def acquire_waiting(lease: Lease, say: Callable[[str], None], progress: Callable[[], str] = lambda: "",
                    poll_s: float | None = None, report_s: float | None = None) -> Attempt:
    """Acquire `lease`, waiting while a live process holds it: one line when the wait starts (the holder's host
    and pid), one every `report_s` (WAIT_REPORT_S) while it lasts, with `progress()`. Returns the acquiring
    Attempt, with `waited_on` set (the holder waited for) when it had to wait."""
    poll_s = WAIT_POLL_S if poll_s is None else poll_s
    report_s = WAIT_REPORT_S if report_s is None else report_s
    started = time.time()
    waited_on: Holder | None = None
    next_report = started + report_s
    while True:
        attempt = lease.acquire()
        if attempt.acquired:
            attempt.waited_on, attempt.waited_s = waited_on, time.time() - started
            return attempt
        holder = attempt.holder
        assert holder is not None
        now = time.time()
        if waited_on is None or holder.lease_id != waited_on.lease_id:
            since = time.strftime("%H:%M:%S", time.localtime(holder.acquired_at)) if holder.acquired_at else "?"
            say(f"waiting: another process runs this job ({holder.describe()}, since {since}); using its "
                f"result when it completes, or taking over if it dies")
            waited_on, next_report = holder, now + report_s
        elif now >= next_report:
            say(f"still waiting for {holder.describe()}: {now - started:.0f} s{progress()}")
            next_report = now + report_s
        time.sleep(poll_s)
