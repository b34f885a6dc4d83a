"""File I/O every layer shares: atomic writes (write, then rename), checkpoints kept with their previous
version, and checkpoint loading with weights_only. Observers hear of each completed write, removal and rename
(`observed`): hilma.mirror pushes a running job's files to an object store as they are written."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from hilma.errors import HilmaUserError

# (event, path, new path) after a write is complete on disk: "written" (path), "removed" (path), "renamed"
# (path -> new path). Called in the writing thread; an observer that raises fails the write's caller.
Observer = Callable[[str, Path, "Path | None"], None]
_OBSERVERS: list[Observer] = []


@contextlib.contextmanager
def observed(observer: Observer):
    """`observer` hears of every write, removal and rename made through this module while the block runs."""
    _OBSERVERS.append(observer)
    try:
        yield
    finally:
        _OBSERVERS.remove(observer)


def _notify(event: str, path: Path, new: Path | None = None) -> None:
    for observer in list(_OBSERVERS):
        observer(event, Path(path), new)


def remove_file(path: Path) -> None:
    """Unlink `path` (if there), and say so to the observers."""
    path = Path(path)
    if path.exists():
        path.unlink(missing_ok=True)
        _notify("removed", path)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write then rename, so a killed process never leaves a half-written file under `path`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _notify("written", path)


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n").encode())


PREVIOUS_SUFFIX = ".prev"  # the checkpoint before the latest, kept beside it


def previous_path(path: Path) -> Path:
    return path.with_name(path.name + PREVIOUS_SUFFIX)


def _atomic_link(src: Path, dst: Path, hard_link: bool = True) -> None:
    """`dst` becomes a copy of `src` in one rename (a hard link, where asked and the filesystem has them)."""
    fd, tmp = tempfile.mkstemp(dir=dst.parent, prefix=f".{dst.name}.", suffix=".tmp")
    os.close(fd)
    os.unlink(tmp)
    try:
        if hard_link:
            try:
                os.link(src, tmp)
            except OSError:  # a filesystem without hard links
                hard_link = False
        if not hard_link:
            shutil.copy2(src, tmp)
        os.replace(tmp, dst)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_torch_save(obj: Any, path: Path) -> None:
    """torch.save, atomically, keeping the file it replaces as `<name>.prev`: a latest checkpoint damaged
    after it was written (a full disk, a copy cut short) leaves the previous one to resume from. `path`
    exists at every moment once written: the old file is linked aside before the new one is renamed in."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            _atomic_link(path, previous_path(path))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _notify("written", path)  # an observer sees `<name>.prev` beside it: the file it replaced


def _torch_load(path: Path) -> Any:
    return torch.load(path, map_location="cpu", weights_only=True)


def load_checkpoint(path: Path) -> Any:
    """Checkpoints are untrusted input: tensors and plain containers only."""
    path = Path(path)
    if not path.exists():
        raise HilmaUserError(f"{path}: checkpoint not found")
    try:
        return _torch_load(path)
    except Exception as exc:  # a truncated or foreign file
        raise HilmaUserError(f"{path}: not a readable hilma checkpoint ({type(exc).__name__})") from None


def state_dict_mismatch(exc: RuntimeError) -> str:
    """The first line of torch's load_state_dict error that names a tensor (its first line names only the class)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return (lines[1] if len(lines) > 1 else lines[0]).rstrip(".") if lines else type(exc).__name__


# ---------------------------------------------------------------- state of envs and loops, for checkpoints
# Checkpoints load with weights_only: numpy state goes in as tensors (bit for bit, dtype kept) and numpy
# generators as their bit generator's state (a dict of ints and strings).


NO_ENV_STATE = "resumes without the env state"  # the note for a checkpoint written before it was kept


def array_state(a: np.ndarray | None) -> torch.Tensor | None:
    """A copy of `a` as a tensor of the same dtype (None stays None)."""
    return None if a is None else torch.from_numpy(np.array(a, order="C", copy=True))


def state_array(t: torch.Tensor | None) -> np.ndarray | None:
    """array_state's inverse: a numpy array of its own (never sharing the loaded tensor's memory)."""
    return None if t is None else np.array(t.numpy(), copy=True)


def rng_state(rng: np.random.Generator) -> dict:
    return rng.bit_generator.state


def set_rng_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state


def set_aside(path: Path, tag: str) -> Path:
    """Rename `path` to `<name>.<tag>-<time>` (never over an earlier one) and return the new path."""
    stem = f"{path.name}.{tag}-{time.strftime('%Y%m%dT%H%M%S')}"
    dst, n = path.with_name(stem), 1
    while dst.exists():
        n += 1
        dst = path.with_name(f"{stem}-{n}")
    path.rename(dst)
    _notify("renamed", path, dst)
    return dst


def load_latest_checkpoint(path: Path, log: Callable[[str], None] = print) -> Any | None:
    """A job's own checkpoint to resume from, or None to start from scratch (there is none yet).

    An unreadable latest checkpoint is renamed `*.corrupt-<time>` and the previous one (`<name>.prev`) is
    used instead, with one line said through `log`; if that is unreadable too it is set aside as well and
    the job starts from scratch. Nothing is deleted."""
    path = Path(path)
    prev = previous_path(path)
    bad: list[tuple[Path, str]] = []
    for candidate in (path, prev):
        if not candidate.exists():
            continue
        try:
            state = _torch_load(candidate)
        except Exception as exc:
            bad.append((candidate, type(exc).__name__))
            continue
        if bad:  # the latest was unreadable; resume from the previous one, which becomes the latest
            kept = set_aside(path, "corrupt")
            _atomic_link(prev, path, hard_link=False)  # two files: damage to one leaves the other
            _notify("written", path)
            log(f"{path}: unreadable checkpoint ({bad[0][1]}), kept as {kept.name}; resumed from the previous "
                f"one ({prev.name})")
        elif candidate == prev:
            _atomic_link(prev, path, hard_link=False)
            _notify("written", path)
            log(f"{path}: missing; resumed from the previous checkpoint ({prev.name})")
        return state
    if bad:
        what = ", ".join(f"{p.name} ({err})" for p, err in bad)
        kept = ", ".join(set_aside(p, "corrupt").name for p, _ in bad)
        log(f"{path}: no readable checkpoint ({what} unreadable; kept aside as {kept}); starting from scratch")
    return None


def read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):  # missing, unreadable, not UTF-8, not JSON
        return None
