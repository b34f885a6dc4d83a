"""Render clips offscreen (MuJoCo's Renderer) into one video: each frame the scene with its decoration geoms, the
text band above it, an inset if the task gives one."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Iterator, Sequence

import mujoco
import numpy as np

from hilma.errors import HilmaUserError
from hilma.eval.video.clip import Clip, Frame, RenderedVideo
from hilma.eval.video.encode import VideoWriter
from hilma.eval.video.geoms import add_to_scene, body_geom_colours, recolour
from hilma.eval.video.overlay import band_height, paste_inset, text_band
from hilma.progress import Progress

# [choice] 640x480 at 25 fps: a text line of about 80 characters stays readable and a disc of 0.3 m is tens of
# pixels at a whole attempt's framing; the software renderer of a machine without a GPU still draws it quickly
# enough.
WIDTH, HEIGHT, FPS = 640, 480, 25


def scene_size(width: int, height: int, text_lines: int) -> tuple[int, int]:
    """(width, height) of the rendered scene under a band of `text_lines` lines, in a width x height frame."""
    h = height - band_height(width, text_lines)
    if h < 16:
        raise HilmaUserError(f"video: a {width}x{height} frame leaves no room for the scene under "
                             f"{text_lines} text lines")
    return width, h


def open_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen renderer on a copy of the model (the model evaluated is left as it is) whose offscreen buffer
    fits the size. HilmaUserError if offscreen GL is unavailable."""
    model = copy.copy(model)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    # [choice] No shadows and no multisampling: on a machine without a GPU (Mesa's software renderer) the shadow
    # pass and 4x multisampling each multiply the cost of a frame (BENCHMARKS.md, "Evaluation videos"), and robot,
    # load and discs read without them.
    model.vis.quality.offsamples = 0
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:
        backend = os.environ.get("MUJOCO_GL", "") or "default (glfw)"
        raise HilmaUserError(f"video: offscreen rendering unavailable with MUJOCO_GL={backend} "
                             f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                             "set MUJOCO_GL=egl before starting Python, or ask for no video") from None
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    return renderer


def frame_stride(dt_s: float, fps: float) -> int:
    """Every how many recorded rows a frame is drawn (the video plays at real time, as near `fps` as rows allow)."""
    return max(1, int(round(1.0 / (dt_s * fps))))


def _draw(renderer: mujoco.Renderer, cam: mujoco.MjvCamera, clip: Clip, colours: dict[int, np.ndarray],
          frame: Frame, frame_w: int, frame_h: int) -> np.ndarray:
    """One frame (frame_h, frame_w, 3): the text band, under it the scene with the clip's decorations."""
    deco = clip.decorations
    renderer.update_scene(frame.data, camera=cam)
    recolour(renderer.scene, colours)
    add_to_scene(renderer.scene, deco.geoms(frame))
    scene = renderer.render()
    inset = deco.inset(frame)
    if inset is not None:
        scene = paste_inset(scene, inset)
    band_h = frame_h - renderer.height
    image = np.empty((frame_h, frame_w, 3), dtype=np.uint8)
    if band_h:
        image[:band_h] = text_band(frame_w, band_h, deco.text(frame))
    image[band_h:] = scene
    return image


def _rows(clip: Clip, stride: int) -> list[int]:
    """The qpos rows drawn: every stride-th, and the last (the clip's end is always shown)."""
    rows = list(range(0, len(clip.qpos), stride))
    return rows if rows[-1] == len(clip.qpos) - 1 else rows + [len(clip.qpos) - 1]


def frame_count(clip: Clip, fps: float) -> int:
    """How many frames clip_frames yields."""
    return len(_rows(clip, frame_stride(clip.dt_s, fps))) + int(round(clip.hold_end_s * fps))


def clip_frames(clip: Clip, renderer: mujoco.Renderer, frame_w: int, frame_h: int, fps: float
                ) -> Iterator[np.ndarray]:
    """The clip's frames: every stride-th row of its qpos and its last row, then (hold_end_s) the last row again
    as a final frame, held."""
    model = renderer.model
    data = mujoco.MjData(model)
    cam = clip.camera.mjv(model)
    colours = body_geom_colours(model, clip.decorations.body_colours())
    rows = _rows(clip, frame_stride(clip.dt_s, fps))
    for k in rows:
        data.qpos[:] = clip.qpos[k]
        mujoco.mj_forward(model, data)
        yield _draw(renderer, cam, clip, colours, Frame(step=k, time_s=k * clip.dt_s, data=data, final=False),
                    frame_w, frame_h)
    hold = int(round(clip.hold_end_s * fps))
    if hold:
        image = _draw(renderer, cam, clip, colours,
                      Frame(step=rows[-1], time_s=rows[-1] * clip.dt_s, data=data, final=True), frame_w, frame_h)
        for _ in range(hold):  # one image: repeated, not rendered again
            yield image


def write_clips(model: mujoco.MjModel, clips: Sequence[Clip], path: Path, *, width: int = WIDTH,
                height: int = HEIGHT, fps: float = FPS) -> RenderedVideo:
    """Render `clips` one after the other into one width x height video at `path` (MP4; GIF if asked or without
    ffmpeg). Every clip must share one dt_s (the video plays at real time)."""
    clips = [c for c in clips if len(c.qpos)]
    if not clips:
        raise HilmaUserError(f"video: nothing to render for {path}")
    if len({c.dt_s for c in clips}) != 1:
        raise ValueError("the clips of one video must share one dt_s")
    lines = max(c.decorations.text_lines for c in clips)
    scene_w, scene_h = scene_size(width, height, lines)
    stride = frame_stride(clips[0].dt_s, fps)
    real_fps = 1.0 / (clips[0].dt_s * stride)
    renderer = open_renderer(model, scene_w, scene_h)
    writer = VideoWriter(path, width, height, real_fps)
    bar = Progress(sum(frame_count(c, real_fps) for c in clips), f"[video] {Path(path).name}", "frames")
    counts = []
    try:
        for k, clip in enumerate(clips):
            n = 0
            for image in clip_frames(clip, renderer, width, height, real_fps):
                writer.write(image)
                n += 1
                bar.update(1, f"clip {k + 1}/{len(clips)}")
            counts.append(n)
        written = writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        bar.close()
        renderer.close()
    return RenderedVideo(written, real_fps, tuple(counts))
