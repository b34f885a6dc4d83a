"""Progress of the loops that take long (evaluation attempts, collection, training steps and iterations).

Where it shows:
- a tqdm bar on stderr when stderr is a terminal (counts, rate, ETA);
- inside a Ray worker, Ray's `ray.experimental.tqdm_ray` bar: the worker prints its state to its stdout, Ray
  forwards it, and the driver draws the bars (one per job, none interleaved with the job's log lines);
- periodic lines (`desc: 3/8 attempts ...  12 s elapsed, ETA 40 s`) when stderr is not a terminal (a log file,
  CI, a pipe), where a bar's carriage returns would be noise. Loops that already log a line every so often
  (the training jobs) pass `lines=False` and keep their own lines.

`HILMA_PROGRESS=bar|lines|off` forces one. A Ray worker cannot see the driver's terminal: the driver calls
`share_with_workers()` before Ray starts, and the workers of a local Ray inherit the choice through the
environment (a worker that finds none prints no bar: its job's own lines remain).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

ENV = "HILMA_PROGRESS"
MODES = ("bar", "lines", "off")
LINE_EVERY_S = 10.0


def in_ray_worker() -> bool:
    ray = sys.modules.get("ray")
    if ray is None:
        return False
    try:
        return ray._private.worker.global_worker.mode == ray.WORKER_MODE
    except Exception:  # noqa: BLE001 - Ray half-imported or shut down: not a worker
        return False


def mode() -> str:
    forced = os.environ.get(ENV, "").strip().lower()
    if forced in MODES:
        return forced
    if in_ray_worker():
        return "lines"
    return "bar" if _isatty(sys.stderr) else "lines"


def share_with_workers() -> None:
    """Before Ray starts (its local workers inherit the environment): bars in the workers if and only if the
    driver's stderr is a terminal."""
    os.environ.setdefault(ENV, mode())


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def fmt_s(seconds: float | None) -> str:
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


def status(message: str) -> None:
    """One line on stderr saying what a command is doing (stdout stays for its results, e.g. --json)."""
    print(message, file=sys.stderr, flush=True)


class Progress:
    """A count towards `total` in `unit`s: `update(n)` / `set(n)`, a short `note` beside it, `close()` at the
    end. Usable as a context manager. `start` is the count already done (a resumed job)."""

    def __init__(self, total: int, desc: str, unit: str = "it", *, start: int = 0, lines: bool = True,
                 every_s: float = LINE_EVERY_S):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.n = self.start = int(start)
        self.note = ""
        self.every_s = every_s
        self.t0 = time.time()
        self.mode = mode()
        self._bar = None
        self._ray = False
        self._lines = lines and self.mode == "lines"
        self._last_line = 0.0
        self._printed: tuple | None = None
        self._closed = False
        if self.mode == "bar":
            self._open_bar()
        elif self._lines:
            self._line()

    def _open_bar(self) -> None:
        if in_ray_worker():
            try:
                from ray.experimental.tqdm_ray import tqdm as ray_tqdm
            except ImportError:
                self._lines = True
                return
            self._ray = True
            with self._worker_stdout():
                self._bar = ray_tqdm(total=self.total, desc=self.desc, unit=self.unit)
                if self.n:
                    self._bar.update(self.n)
        else:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.n, desc=self.desc, unit=self.unit, file=sys.stderr,
                             dynamic_ncols=True, leave=True)

    @contextlib.contextmanager
    def _worker_stdout(self):
        """tqdm_ray prints its state to stdout for Ray to forward; a job may have redirected sys.stdout (rsl-rl's
        prints go to a log file), so it prints to the process's own stdout, the one Ray reads."""
        if sys.stdout is sys.__stdout__ or sys.__stdout__ is None:
            yield
        else:
            with contextlib.redirect_stdout(sys.__stdout__):
                yield

    def update(self, n: int = 1, note: str | None = None) -> None:
        self.set(self.n + n, note)

    def set(self, n: int, note: str | None = None) -> None:
        delta, self.n = int(n) - self.n, int(n)
        if note is not None:
            self.note = note
        if self._bar is not None:
            if self._ray:
                with self._worker_stdout():
                    if note is not None and f"{self.desc} ({note})" != self._bar._desc:
                        self._bar.set_description(f"{self.desc} ({note})")  # sent at most once a second
                    self._bar.update(delta)
            else:
                if note is not None:
                    self._bar.set_postfix_str(note, refresh=False)
                self._bar.update(delta)
        elif self._lines and time.time() - self._last_line >= self.every_s:
            self._line()

    def eta_s(self) -> float | None:
        done = self.n - self.start
        if done <= 0:
            return None
        return (time.time() - self.t0) / done * max(self.total - self.n, 0)

    def _line(self) -> None:
        self._last_line = time.time()
        self._printed = (self.n, self.note)
        elapsed = time.time() - self.t0
        left = None if self.n >= self.total else self.eta_s()
        eta = "" if left is None else f", ETA {fmt_s(left)}"
        note = f" ({self.note})" if self.note else ""
        print(f"{self.desc}: {self.n:,}/{self.total:,} {self.unit}{note}, {fmt_s(elapsed)} elapsed{eta}",
              file=sys.stderr, flush=True)

    def close(self, note: str | None = None) -> None:
        if self._closed:
            return
        self._closed = True
        if note is not None:
            self.note = note
        if self._bar is not None:
            if self._ray:
                with self._worker_stdout():
                    if note is not None:
                        self._bar._desc = f"{self.desc} ({note})"  # close() sends it
                    self._bar.close()
            else:
                if note is not None:
                    self._bar.set_postfix_str(note, refresh=False)
                self._bar.close()
        elif self._lines and self._printed != (self.n, self.note):
            self._line()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
