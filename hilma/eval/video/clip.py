"""What a video shows, task-independent: clips (a recorded qpos sequence, a camera) and the decorations a task's
evaluation draws on each frame (extra scene geoms, text lines, an optional inset image)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import mujoco
import numpy as np

from hilma.errors import HilmaUserError
from hilma.eval.video.camera import Camera
from hilma.eval.video.geoms import RGBA, SceneGeom


@dataclass(frozen=True)
class Frame:
    """One frame being rendered: `data` is forward-computed at row `step` of the clip's qpos (time `time_s`);
    `final` on the frames that hold the clip's end on screen."""

    step: int
    time_s: float
    data: mujoco.MjData
    final: bool


class Decorations:
    """What a task draws over one clip: nothing by default; a task's evaluation overrides what it needs. The
    model evaluated is never changed: colours and geoms go into the rendered scene only.
    `text_lines` is how many lines `text` returns (the text band's height)."""

    text_lines: int = 0

    def body_colours(self) -> Mapping[str, RGBA]:
        """Bodies drawn in another colour than the model's (every geom of the body), by body name."""
        return {}

    def geoms(self, frame: Frame) -> Sequence[SceneGeom]:
        return ()

    def text(self, frame: Frame) -> Sequence[str]:
        return ()

    def inset(self, frame: Frame) -> np.ndarray | None:
        """An RGB image, or a 2-D array (a depth image) shown grey, in the scene's top right corner."""
        return None


@dataclass(frozen=True, eq=False)
class Clip:
    """A recorded run of the model: qpos rows (T, nq) `dt_s` apart, seen from `camera`, decorated; its last
    frame stays on screen `hold_end_s` (with Frame.final) so that the end can be read."""

    qpos: np.ndarray
    dt_s: float
    camera: Camera
    decorations: Decorations = field(default_factory=Decorations)
    hold_end_s: float = 0.0


@dataclass(frozen=True)
class VideoRequest:
    """Where a video goes, and which attempt it shows: 1-based, or None for every attempt in order."""

    path: Path
    attempt: int | None = None

    def attempt_indices(self, attempts: int) -> list[int]:
        """0-based indices of the attempts to render, out of `attempts`; a one-line error if out of range."""
        if self.attempt is None:
            return list(range(attempts))
        if not 1 <= self.attempt <= attempts:
            raise HilmaUserError(f"video attempt {self.attempt} is out of range: the suite has {attempts} "
                                 f"attempt{'s' if attempts != 1 else ''} (1-{attempts})")
        return [self.attempt - 1]


@dataclass(frozen=True)
class RenderedVideo:
    """A video written: its file, frame rate, and the number of frames of each clip in order."""

    path: Path
    fps: float
    clip_frames: tuple[int, ...]
