"""NavLoad's evaluation video: each filmed attempt from a fixed camera that frames its whole course, the goal
and precision discs and a goal marker drawn on the floor, a text line (method, domain, attempt, time, load-goal
distance, and the outcome at the end)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from hilma.envs.navload import LOAD, Episode
from hilma.eval.navload import AttemptEnd
from hilma.eval.video import Clip, Decorations, Frame, RenderedVideo, SceneGeom, fit_camera, write_clips
from hilma.eval.video.geoms import floor_grid
from hilma.spec.suite import NavLoadSuite

GOAL_DISC_RGBA = (0.15, 0.45, 1.0, 0.35)
PRECISION_DISC_RGBA = (0.1, 0.85, 0.3, 0.55)
MARKER_RGBA = (0.95, 0.1, 0.1, 1.0)
# [choice] The load drawn yellow in the video: the model's load and the Go1's trunk are both orange, and a
# pushing robot and its load would read as one body.
LOAD_RGBA = (0.92, 0.76, 0.22, 1.0)
MARKER_HEIGHT_M = 0.3
# [choice] From the -y side, 60 degrees down: the image's x runs right and y up, as in plot_paths' panels (a
# frame and the path plot read the same way); steep enough that no sky (MuJoCo draws it black without a skybox,
# the black band of the earlier trunk camera at -18 degrees) is ever in view, oblique enough that the robot's
# legs and the load's height show.
AZIMUTH_DEG, ELEVATION_DEG = 90.0, -60.0
ROBOT_HALF_LENGTH_M = 0.35  # the Go1's trunk and legs reach about this far around its base
HOLD_END_S = 1.5  # how long the outcome stays on screen after each attempt
GRID_SPACING_M = 0.5  # [choice] floor lines every 0.5 m: distances to the goal can be judged against them
GRID_BEYOND_M = 3.0


@dataclass(frozen=True, eq=False)
class FilmedAttempt:
    """One recorded protocol attempt: its index in the suite (0-based), start and goal, qpos rows, how it ended."""

    index: int
    episode: Episode
    goal: str
    qpos: np.ndarray
    end: AttemptEnd


def outcome(end: AttemptEnd, success_radius_m: float, precision_radii_m: Sequence[float]) -> str:
    """The attempt's result in the protocol's terms: fell, at rest within the finest disc reached, entered the
    success disc only, or timed out outside it."""
    if end.fell:
        return f"fell at {end.end_time_s:.1f} s"
    for r in sorted(precision_radii_m):
        if end.rests_within(r):
            return f"at rest within {r:g} m ({end.final_dist_m:.2f} m)"
    if end.entered:
        rest = f"at rest at {end.final_dist_m:.2f} m" if end.at_rest else "timeout, not at rest"
        return f"entered {success_radius_m:g} m at {end.entry_time_s:.1f} s; {rest}"
    return f"timeout: {end.final_dist_m:.2f} m from the goal"


class NavLoadDecorations(Decorations):
    """The goal disc (Table I's success radius), the coarsest precision disc and a marker pole at the goal over a
    floor grid (`floor`); two text lines: who and which attempt, then time, distance and, once they happened,
    the entry and the outcome."""

    text_lines = 2

    def __init__(self, *, title: str, goal_xy: tuple[float, float], load_body: int, success_radius_m: float,
                 precision_radius_m: float | None, entry_time_s: float | None, outcome: str,
                 floor: Sequence[SceneGeom] = ()):
        self.title, self.goal, self.load_body = title, np.asarray(goal_xy, dtype=np.float64), load_body
        self.success_radius, self.entry_time, self.outcome = success_radius_m, entry_time_s, outcome
        geoms = [*floor, SceneGeom.disc(goal_xy, success_radius_m, GOAL_DISC_RGBA, z_m=0.002)]
        if precision_radius_m is not None:
            geoms.append(SceneGeom.disc(goal_xy, precision_radius_m, PRECISION_DISC_RGBA, z_m=0.004))
        geoms += [SceneGeom.pole(goal_xy, MARKER_HEIGHT_M, 0.008, MARKER_RGBA),
                  SceneGeom.sphere((goal_xy[0], goal_xy[1], MARKER_HEIGHT_M), 0.03, MARKER_RGBA)]
        self._geoms = tuple(geoms)

    def body_colours(self) -> dict[str, tuple[float, float, float, float]]:
        return {LOAD: LOAD_RGBA}

    def geoms(self, frame: Frame) -> Sequence[SceneGeom]:
        return self._geoms

    def text(self, frame: Frame) -> Sequence[str]:
        d = float(np.linalg.norm(frame.data.xpos[self.load_body, :2] - self.goal))
        line = f"t {frame.time_s:5.1f} s   load to goal {d:.2f} m"
        if frame.final:
            line += f"   |   {self.outcome}"
        elif self.entry_time is not None and frame.time_s >= self.entry_time:
            line += f"   |   entered {self.success_radius:g} m at {self.entry_time:.1f} s"
        return self.title, line


def _framed_points(model: mujoco.MjModel, attempt: FilmedAttempt, success_radius_m: float) -> np.ndarray:
    """What the camera must keep in view through the attempt: the robot's and the load's course (with their
    size around them), the goal disc's rim and the marker's top."""
    load_q = int(model.jnt_qposadr[model.joint(f"{LOAD}_root").id])
    robot, load = attempt.qpos[:, 0:3], attempt.qpos[:, load_q:load_q + 3]
    around = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], dtype=np.float64)
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    gx, gy = attempt.episode.goal_xy
    rim = np.stack([gx + success_radius_m * np.cos(ring), gy + success_radius_m * np.sin(ring),
                    np.zeros_like(ring)], axis=1)
    pts = [robot, load, rim, np.array([[gx, gy, MARKER_HEIGHT_M]])]
    pts += [robot + ROBOT_HALF_LENGTH_M * a for a in around]
    pts += [load + 0.2 * a for a in around]
    return np.concatenate(pts, axis=0)


def navload_clips(model: mujoco.MjModel, attempts: Sequence[FilmedAttempt], total: int, suite: NavLoadSuite,
                  method: str, domain: str, dt_s: float, width: int, height: int) -> list[Clip]:
    """One clip per filmed attempt, each with its own fixed camera."""
    from hilma.eval.video.render import scene_size

    load_body = model.body(LOAD).id
    precision = max(suite.precision_radii_m) if suite.precision_radii_m else None
    scene_w, scene_h = scene_size(width, height, NavLoadDecorations.text_lines)
    clips = []
    for a in attempts:
        # [choice] A fixed camera per attempt, fitted to the attempt's whole recorded course: the goal never
        # leaves the frame (a camera tracking the load loses it when the load is pushed past it) and motion
        # reads against the still floor and discs; the attempt's end is known before rendering starts.
        points = _framed_points(model, a, suite.success_radius_m)
        camera = fit_camera(points, azimuth_deg=AZIMUTH_DEG, elevation_deg=ELEVATION_DEG,
                            fovy_deg=float(model.vis.global_.fovy), width=scene_w, height=scene_h)
        # the grid reaches past the framed points as far as the oblique view shows floor around them
        floor = floor_grid(tuple(points[:, :2].min(axis=0) - GRID_BEYOND_M),
                           tuple(points[:, :2].max(axis=0) + GRID_BEYOND_M), GRID_SPACING_M)
        title = f"{method}  on {domain}   attempt {a.index + 1}/{total}: goal {a.goal}"
        deco = NavLoadDecorations(title=title, goal_xy=a.episode.goal_xy, load_body=load_body,
                                  success_radius_m=suite.success_radius_m, precision_radius_m=precision,
                                  entry_time_s=a.end.entry_time_s,
                                  outcome=outcome(a.end, suite.success_radius_m, suite.precision_radii_m),
                                  floor=floor)
        clips.append(Clip(a.qpos, dt_s, camera, deco, hold_end_s=HOLD_END_S))
    return clips


def write_navload_video(model: mujoco.MjModel, attempts: Sequence[FilmedAttempt], total: int, suite: NavLoadSuite,
                        method: str, domain: str, path: Path, *, dt_s: float, width: int | None = None,
                        height: int | None = None) -> RenderedVideo:
    """The filmed attempts one after the other in one video at `path`."""
    from hilma.eval.video import HEIGHT, WIDTH

    width, height = width or WIDTH, height or HEIGHT
    clips = navload_clips(model, attempts, total, suite, method, domain, dt_s, width, height)
    return write_clips(model, clips, path, width=width, height=height)
