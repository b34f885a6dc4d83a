"""Offscreen video of an evaluation episode: MuJoCo Renderer, trunk-tracking camera, MP4 via ffmpeg or GIF."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np

from hilma.errors import HilmaUserError

VIDEO_SECONDS = 10.0
WIDTH, HEIGHT, FPS = 320, 240, 25


def _ffmpeg() -> str | None:
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg  # ships its own binary in the wheel, if installed

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return None


def render_frames(model: mujoco.MjModel, qpos: np.ndarray, *, stride: int = 1, width: int = WIDTH,
                  height: int = HEIGHT, body: str = "trunk") -> list[np.ndarray]:
    """RGB frames of qpos[::stride], camera tracking `body`. HilmaUserError if offscreen GL is unavailable."""
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:
        backend = os.environ.get("MUJOCO_GL", "") or "default (glfw)"
        raise HilmaUserError(f"video: offscreen rendering unavailable with MUJOCO_GL={backend} "
                             f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                             "set MUJOCO_GL=egl before starting Python, or drop --video") from None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = max(0, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body))
    cam.distance, cam.elevation, cam.azimuth = 1.3, -18.0, 135.0
    data = mujoco.MjData(model)
    frames = []
    try:
        for q in qpos[::stride]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return frames


def encode(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """MP4 (H.264, else MPEG-4) through an ffmpeg binary; without one, a GIF next to `path` (Pillow)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    exe = _ffmpeg() if path.suffix.lower() != ".gif" else None
    if exe:
        h, w = frames[0].shape[:2]
        raw = b"".join(np.ascontiguousarray(f).tobytes() for f in frames)
        for codec in ("libx264", "mpeg4"):
            cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
                   "-r", f"{fps:g}", "-i", "-", "-c:v", codec, "-pix_fmt", "yuv420p", str(path)]
            if subprocess.run(cmd, input=raw, capture_output=True).returncode == 0:
                return path
    try:
        from PIL import Image
    except ImportError:
        raise HilmaUserError(f"video: no ffmpeg and no Pillow to write {path}") from None
    gif = path if path.suffix.lower() == ".gif" else path.with_suffix(".gif")
    images = [Image.fromarray(f) for f in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return gif


def write_video(model: mujoco.MjModel, qpos: np.ndarray, path: Path, *, policy_dt_s: float,
                fps: int = FPS, width: int = WIDTH, height: int = HEIGHT) -> Path:
    """qpos: (T, nq) at the policy rate. Returns the file written (a .gif if no ffmpeg is installed)."""
    if len(qpos) == 0:
        raise HilmaUserError(f"video: nothing to render for {path}")
    stride = max(1, int(round(1.0 / (policy_dt_s * fps))))
    frames = render_frames(model, np.asarray(qpos), stride=stride, width=width, height=height)
    return encode(frames, path, 1.0 / (policy_dt_s * stride))
