"""StepOStone's evaluation video: one trial from a camera tracking the robot over its course of stones (a stone hit
drawn knocked down from then on), the planner's depth image inset (what the policy saw at each planner step), and a
text line (method, suite, trial, time, distance along the course, stones hit so far, and how the trial ended)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from hilma.envs.stepostone import COURSE_START
from hilma.envs.stepostone_course import STONE_RGBA, Stones
from hilma.envs.stepostone_course import stone_geoms as course_stone_geoms
from hilma.eval.video import Clip, Decorations, Frame, RenderedVideo, SceneGeom, TrackingCamera, write_clips
from hilma.eval.video.geoms import floor_grid

HOLD_END_S = 1.5
# [choice] A camera tracking the trunk from behind-left, 35 degrees down, 2 m away: the stones the next swings
# reach and the legs over them are both in view.
DISTANCE_M, AZIMUTH_DEG, ELEVATION_DEG = 2.0, 135.0, -35.0


HIT_RGBA = (0.78, 0.24, 0.18, 1.0)  # a stone the robot hit (lying where it fell, where the task knocks it down)


@dataclass(frozen=True, eq=False)
class FilmedTrial:
    """One recorded trial: its index, qpos rows at the controller rate, the depth images the planner saw (the
    recorded row each was taken at, the image; none for a state-only planner), how it ended, its course, the row
    from which each stone counts as hit (-1: never; the end of the controller step that hit it) and whether the
    task knocked hit stones down (StepOStoneTask.knock_down_hit_stones)."""

    index: int
    qpos: np.ndarray
    depth: Sequence[tuple[int, np.ndarray]]
    outcome: str
    stones: Stones
    hit_row: np.ndarray
    knocked_down: bool = True


def stone_geoms_at(stones: Stones, hit: np.ndarray, knocked_down: bool = True) -> list[SceneGeom]:
    """The course as drawn at one frame: each stone standing, or where `hit` (K,) in HIT_RGBA, lying on its side
    (tipped forward about its long axis) where `knocked_down` (the env took it off the course)."""
    out = []
    for (x, y), yaw, (w, l, h), was_hit in zip(stones.centre_xy, stones.yaw, stones.half_size, hit):
        c, s = math.cos(yaw), math.sin(yaw)
        mat = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
        if was_hit and knocked_down:  # its height now lies along the course, its width is its height
            out.append(SceneGeom("box", (x + c * (w + h), y + s * (w + h), w), (h, l, w), HIT_RGBA, mat, shadow=True))
        else:
            out.append(SceneGeom("box", (x, y, h), (w, l, h), HIT_RGBA if was_hit else STONE_RGBA, mat, shadow=True))
    return out


class StepOStoneDecorations(Decorations):
    """A floor grid, the course's stones as they stood or fell at each frame (the model's own are hidden), the
    latest depth image as the inset, two text lines: who and which trial, then time, the distance along the course
    and the stones hit so far, and at the end the outcome."""

    text_lines = 2

    def __init__(self, *, title: str, trial: FilmedTrial, dt_s: float, floor: Sequence[SceneGeom]):
        self.title, self.trial, self.dt, self.floor = title, trial, dt_s, tuple(floor)
        self.rows = np.array([r for r, _ in trial.depth], dtype=np.int64)

    def hit(self, step: int) -> np.ndarray:
        """(K,) the stones hit by recorded row `step`."""
        k = self.trial.hit_row
        return (k >= 0) & (k <= step)

    def geoms(self, frame: Frame) -> Sequence[SceneGeom]:
        return (*self.floor, *stone_geoms_at(self.trial.stones, self.hit(frame.step), self.trial.knocked_down))

    def inset(self, frame: Frame) -> np.ndarray | None:
        if not len(self.rows):
            return None
        k = max(int(np.searchsorted(self.rows, frame.step, side="right")) - 1, 0)
        return self.trial.depth[k][1]

    def text(self, frame: Frame) -> Sequence[str]:
        along = float(self.trial.qpos[min(frame.step, len(self.trial.qpos) - 1), 0] - COURSE_START[0])
        line = f"t {frame.time_s:5.1f} s   along the course {along:5.2f} m"
        if frame.final and self.trial.outcome:
            line += f"   |   {self.trial.outcome}"
        else:  # the outcome says how many at the end; the line has no room for both
            line += f"   stones hit {int(self.hit(frame.step).sum())} (red)"
        return self.title, line


def write_stepostone_video(model: mujoco.MjModel, trial: FilmedTrial, total: int, method: str, suite: str,
                           path: Path, *, dt_s: float) -> RenderedVideo:
    """`model`: a copy of the trial's own model; its visual statistics are set here, and its stone geoms hidden:
    the decorations draw the stones as they stood or fell at each frame."""
    from hilma.eval.video import FPS, HEIGHT, WIDTH

    model.geom_rgba[course_stone_geoms(model), 3] = 0.0
    xy = trial.qpos[:, :2]
    # The parked stones (PARKED_XY, a kilometre away) make the compiled model's extent ~1 km, and the renderer's
    # clipping planes scale with it: nothing near the robot would be drawn. The rendered scene is the course's.
    model.stat.extent = 2.0
    model.stat.center[:2] = xy.mean(axis=0)
    floor = floor_grid(tuple(xy.min(axis=0) - 3.0), tuple(xy.max(axis=0) + 3.0), 0.5)
    deco = StepOStoneDecorations(title=f"{method}  on {suite}   trial {trial.index + 1}/{total}", trial=trial,
                                 dt_s=dt_s, floor=floor)
    clip = Clip(trial.qpos, dt_s, TrackingCamera("trunk", DISTANCE_M, AZIMUTH_DEG, ELEVATION_DEG), deco,
                hold_end_s=HOLD_END_S)
    return write_clips(model, [clip], path, width=WIDTH, height=HEIGHT, fps=FPS)
