"""Dribble's evaluation video: each filmed episode from a camera tracking the robot, the commanded ball direction
as an arrow from the ball, the ball's recent path, and a text line (method, suite, episode, time, commanded and
actual ball speed and direction, robot-ball distance, and how the episode ended)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from hilma.envs.dribble import BALL
from hilma.eval.video import Clip, Decorations, Frame, RenderedVideo, SceneGeom, TrackingCamera, write_clips
from hilma.eval.video.geoms import floor_grid

COMMAND_RGBA = (0.1, 0.8, 0.25, 0.9)
TRAIL_RGBA = (0.95, 0.6, 0.1, 0.8)
ARROW_S = 2.0  # the command arrow is where the ball should be this many seconds on
VELOCITY_S = 0.25  # the ball velocity shown: its displacement over one planner step (the tracking suite's measure)
TRAIL_S = 4.0  # the ball's path over the last few seconds, a dot every 0.2 s
TRAIL_EVERY_S = 0.2
HOLD_END_S = 1.5
# [choice] A camera tracking the trunk from behind-left and 50 degrees down, 3.5 m away: robot, ball and a 2 m
# command arrow stay in view through turns (a fixed camera over a 40 s course would show a dot).
DISTANCE_M, AZIMUTH_DEG, ELEVATION_DEG = 3.5, 135.0, -50.0


@dataclass(frozen=True, eq=False)
class FilmedEpisode:
    """One recorded protocol episode: its index, qpos rows and per-row command (speed m/s, world direction rad)
    at the controller rate, and a line saying how it ended."""

    index: int
    qpos: np.ndarray
    command: np.ndarray
    outcome: str


class DribbleDecorations(Decorations):
    """The commanded direction (an arrow from the ball to where the command would take it in ARROW_S) and the
    ball's recent path over a floor grid; two text lines: who and which episode, then time, command, the ball's
    speed and direction over the last VELOCITY_S and the robot-ball distance, and at the end the outcome."""

    text_lines = 2

    def __init__(self, *, title: str, ball_xy: np.ndarray, ball_body: int, trunk_body: int, command: np.ndarray,
                 dt_s: float, outcome: str, floor: Sequence[SceneGeom]):
        self.title, self.ball_xy, self.ball, self.trunk = title, ball_xy, ball_body, trunk_body
        self.command, self.dt, self.outcome, self.floor = command, dt_s, outcome, tuple(floor)

    def _velocity(self, k: int) -> np.ndarray:
        back = min(k, int(round(VELOCITY_S / self.dt)))
        return (self.ball_xy[k] - self.ball_xy[k - back]) / (back * self.dt) if back else np.zeros(2)

    def geoms(self, frame: Frame) -> Sequence[SceneGeom]:
        k = frame.step
        speed, angle = self.command[min(k, len(self.command) - 1)]
        out = list(self.floor)
        x, y = self.ball_xy[k]
        if np.isfinite(speed) and speed > 0:
            tip = (x + ARROW_S * speed * math.cos(angle), y + ARROW_S * speed * math.sin(angle), 0.02)
            out.append(SceneGeom.arrow((x, y, 0.02), tip, 0.03, COMMAND_RGBA))
        every = max(1, int(round(TRAIL_EVERY_S / self.dt)))
        for px, py in self.ball_xy[max(0, k - int(TRAIL_S / self.dt)):k:every]:
            out.append(SceneGeom.sphere((px, py, 0.01), 0.015, TRAIL_RGBA))
        return out

    def text(self, frame: Frame) -> Sequence[str]:
        k = frame.step
        speed, angle = self.command[min(k, len(self.command) - 1)]
        vel = self._velocity(k)
        dist = float(np.linalg.norm(frame.data.xpos[self.ball, :2] - frame.data.xpos[self.trunk, :2]))
        cmd = f"cmd {speed:.2f} m/s @ {math.degrees(angle):4.0f} deg" if np.isfinite(speed) else "cmd -"
        line = (f"t {frame.time_s:5.1f} s   {cmd}   ball {np.linalg.norm(vel):.2f} m/s @ "
                f"{math.degrees(math.atan2(vel[1], vel[0])):4.0f} deg   robot-ball {dist:.2f} m")
        if frame.final:
            line += f"   |   {self.outcome}"
        return self.title, line


def dribble_clips(model: mujoco.MjModel, episodes: Sequence[FilmedEpisode], total: int, method: str, suite: str,
                  dt_s: float) -> list[Clip]:
    ball, trunk = model.body(BALL).id, model.body("trunk").id
    ball_q = int(model.jnt_qposadr[model.body_jntadr[ball]])
    clips = []
    for ep in episodes:
        xy = ep.qpos[:, :2]
        floor = floor_grid(tuple(xy.min(axis=0) - 4.0), tuple(xy.max(axis=0) + 4.0), 0.5)
        deco = DribbleDecorations(title=f"{method}  on {suite}   episode {ep.index + 1}/{total}",
                                  ball_xy=ep.qpos[:, ball_q:ball_q + 2], ball_body=ball, trunk_body=trunk,
                                  command=ep.command, dt_s=dt_s, outcome=ep.outcome, floor=floor)
        clips.append(Clip(ep.qpos, dt_s, TrackingCamera("trunk", DISTANCE_M, AZIMUTH_DEG, ELEVATION_DEG), deco,
                          hold_end_s=HOLD_END_S))
    return clips


def write_dribble_video(model: mujoco.MjModel, episodes: Sequence[FilmedEpisode], total: int, method: str,
                        suite: str, path: Path, *, dt_s: float) -> RenderedVideo:
    from hilma.eval.video import FPS, HEIGHT, WIDTH

    return write_clips(model, dribble_clips(model, episodes, total, method, suite, dt_s), path, width=WIDTH,
                       height=HEIGHT, fps=FPS)
