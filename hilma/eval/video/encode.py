"""Frames to a file as they are rendered: MP4 through an ffmpeg pipe (a whole suite's frames would not fit in
memory), or a GIF (Pillow) when the path asks for one or no ffmpeg is installed."""

from __future__ import annotations

import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import numpy as np

from hilma.errors import HilmaUserError


def ffmpeg_exe() -> str | None:
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg  # ships its own binary in the wheel

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return None


@lru_cache(maxsize=4)
def _codec(exe: str) -> str:
    """H.264 where this ffmpeg has it (every browser plays it: MLflow's artifact view), else MPEG-4 part 2."""
    out = subprocess.run([exe, "-hide_banner", "-encoders"], capture_output=True, text=True).stdout
    return "libx264" if " libx264 " in out else "mpeg4"


class VideoWriter:
    """Write RGB frames (height, width, 3) of one size to `path`; close() returns the file written (a .gif
    beside `path` if no ffmpeg is installed)."""

    def __init__(self, path: Path, width: int, height: int, fps: float):
        if width % 2 or height % 2:
            raise HilmaUserError(f"video: frame size {width}x{height} must be even in both directions (H.264)")
        self.path, self.width, self.height, self.fps = Path(path), width, height, fps
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.frames = 0
        self._gif: list = []
        exe = ffmpeg_exe() if self.path.suffix.lower() != ".gif" else None
        self._proc = None
        if exe is None:
            self.path = self.path.with_suffix(".gif")
            return
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
               "-r", f"{fps:g}", "-i", "-", "-c:v", _codec(exe), "-pix_fmt", "yuv420p", "-movflags", "+faststart",
               str(self.path)]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)

    def write(self, frame: np.ndarray) -> None:
        if frame.shape != (self.height, self.width, 3):
            raise ValueError(f"a frame of shape {frame.shape} in a {self.width}x{self.height} video")
        self.frames += 1
        if self._proc is None:
            from PIL import Image

            self._gif.append(Image.fromarray(frame))
            return
        try:
            self._proc.stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
        except BrokenPipeError:
            self._fail()

    def _fail(self):
        err = self._proc.stderr.read().decode(errors="replace").strip().splitlines()
        self._proc.wait()
        raise HilmaUserError(f"video: ffmpeg could not write {self.path}: {err[-1] if err else 'no message'}")

    def close(self) -> Path:
        if self._proc is None:
            if not self._gif:
                raise HilmaUserError(f"video: nothing to write to {self.path}")
            self._gif[0].save(self.path, save_all=True, append_images=self._gif[1:],
                              duration=int(round(1000 / self.fps)), loop=0)
            return self.path
        self._proc.stdin.close()
        if self._proc.wait() != 0:
            self._fail()
        return self.path

    def abort(self) -> None:
        """Stop without a file (an error while rendering)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self.path.unlink(missing_ok=True)
