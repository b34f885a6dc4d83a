"""Evaluation videos, rendered for real (MuJoCo offscreen, MUJOCO_GL=egl): the goal discs where the goal
projects, the text band, the frame size without black rows, every attempt of the protocol in the video (a baseline
env's), a chosen attempt out of range as a one-line error."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco creates a GL context (tests may run without the CLI)

from functools import partial
from pathlib import Path

import mujoco
import numpy as np
import pytest

from conftest import hilma
from hilma.envs.navload import LOAD, Episode, NavLoadDomain, place_episode
from hilma.eval.navload import AttemptEnd, run_protocol
from hilma.eval.video import Clip, Decorations, FixedCamera, SceneGeom, VideoRequest, write_clips
from hilma.eval.video.overlay import BAND_RGB, band_height, paste_inset
from hilma.eval.video.render import clip_frames, open_renderer, scene_size
from hilma.sim.scene import build_scene
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import NavLoadSuite

W, H = 320, 240


@pytest.fixture(scope="module")
def gl():
    """Skip when this machine has no offscreen OpenGL (no EGL/OSMesa driver)."""
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom type='sphere' size='.1'/></worldbody></mujoco>")
    try:
        mujoco.Renderer(m, 8, 8).close()
    except Exception as exc:
        pytest.skip(f"offscreen rendering unavailable with MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {exc}")


@pytest.fixture(scope="module")
def scene():
    """The NavLoad scene (Go1 and the load) and a qpos row: robot at the origin, load at (1, 0)."""
    dom = NavLoadDomain.from_suite(NavLoadSuite(name="x"))
    model = build_scene(RobotSpec(), SimSpec(), objects=(dom.load_object(),))
    qpos = model.key("home").qpos.copy()
    place_episode(qpos, Episode((0.0, 0.0, 0.0), (1.0, 0.0), (2.0, 0.0)), int(model.joint(f"{LOAD}_root").qposadr[0]),
                  dom.load_size_m[2])
    return model, qpos


def navload_clip(model, qpos, goal=(2.0, 0.5), rows=3):
    from hilma.eval.navload_video import FilmedAttempt, navload_clips

    end = AttemptEnd(fell=False, entered=False, at_rest=False, final_dist_m=1.1, end_time_s=0.04, entry_time_s=None,
                     path_len_m=0.0)
    attempt = FilmedAttempt(index=0, episode=Episode((0.0, 0.0, 0.0), (1.0, 0.0), goal), goal="test",
                            qpos=np.tile(qpos, (rows, 1)), end=end)
    return navload_clips(model, [attempt], 1, NavLoadSuite(name="x"), "method", "x", 0.02, W, H)[0]


def test_goal_discs_are_drawn_where_the_goal_projects(gl, scene):
    model, qpos = scene
    clip = navload_clip(model, qpos)
    sw, sh = scene_size(W, H, clip.decorations.text_lines)
    renderer = open_renderer(model, sw, sh)
    try:
        frame = next(clip_frames(clip, renderer, W, H, 25))
    finally:
        renderer.close()
    band = H - sh
    fovy = float(model.vis.global_.fovy)

    def colour(x, y):
        col, row = clip.camera.project(np.array([[x, y, 0.0]]), fovy, sw, sh)[0]
        return frame[band + int(row), int(col)].astype(int)

    inner = colour(2.12, 0.38)  # inside the 0.3 m disc, beside the marker pole
    r, g, b = inner
    assert g > r + 40 and g > b, inner  # the green precision disc
    r, g, b = colour(2.15, 0.1)  # between 0.3 and 0.6 m from the goal (off the floor grid lines)
    assert b > r + 40 and b > g, (r, g, b)  # the blue goal disc
    r, g, b = colour(2.2, 1.3)  # beyond the discs: the grey floor
    assert abs(r - b) < 40 and abs(g - b) < 40, (r, g, b)
    col, row = clip.camera.project(np.array([[1.0, 0.0, 0.17]]), fovy, sw, sh)[0]  # the load's top
    r, g, b = frame[band + int(row), int(col)].astype(int)
    assert r > 150 and g > 120 and b < 100, (r, g, b)  # drawn yellow (the model's orange is the trunk's)


def test_frames_have_the_size_a_text_band_and_no_black_rows(gl, scene, tmp_path):
    model, qpos = scene
    clip = navload_clip(model, qpos)
    renderer = open_renderer(model, *scene_size(W, H, 2))
    try:
        frames = list(clip_frames(clip, renderer, W, H, 25))
    finally:
        renderer.close()
    band = band_height(W, 2)
    assert all(f.shape == (H, W, 3) for f in frames)
    for f in frames:
        assert (f.max(axis=(1, 2)) > 20).all(), "a black row"  # the sky of a camera tilted too little was black
        top = f[:band].reshape(-1, 3)
        assert (top == BAND_RGB).all(axis=1).mean() > 0.6 and (top.min(axis=1) > 200).any()  # dark band, white text
    assert len(frames) == 2 + round(25 * 1.5)  # rows 0 and 2 (stride 2 at 25 fps), then the end held 1.5 s
    assert not np.array_equal(frames[0][:band], frames[-1][:band])  # the outcome appears at the end
    out = write_clips(model, [clip, clip], tmp_path / "v.mp4", width=W, height=H)
    assert out.clip_frames == (len(frames), len(frames)) and out.path.stat().st_size > 1000


def test_decorations_serve_arrows_and_an_inset(gl, scene):
    """What Dribble (a commanded heading arrow) and StepOStone (a depth image inset) will need."""
    model, qpos = scene

    class Arrow(Decorations):
        def geoms(self, frame):
            return (SceneGeom.arrow((0.0, 0.0, 0.5), (0.8, 0.0, 0.5), 0.03, (1.0, 1.0, 0.0, 1.0)),)

        def inset(self, frame):
            return np.linspace(0.5, 3.0, 48 * 64).reshape(48, 64)  # a depth ramp

    cam = FixedCamera((0.5, 0.0, 0.0), 3.0, 90.0, -60.0)
    renderer = open_renderer(model, W, H)
    try:
        frame = next(clip_frames(Clip(qpos[None], 0.02, cam, Arrow()), renderer, W, H, 25))
    finally:
        renderer.close()
    for x in (0.1, 0.4, 0.7):  # yellow from the arrow's start to near its tip
        col, row = cam.project(np.array([[x, 0.0, 0.5]]), float(model.vis.global_.fovy), W, H)[0]
        r, g, b = frame[int(row), int(col)].astype(int)
        assert r > 150 and g > 150 and b < 100, (x, r, g, b)
    # the inset at the top right, scaled to a third of the frame (107 x 80), framed white: near depth dark
    assert (frame[3, W - 5] == 255).all() and frame[4, W - 5].max() < 30 and frame[83, W - 5].min() > 225
    inset = paste_inset(np.zeros((90, 120, 3), np.uint8), np.full((30, 40), 2.0))
    assert (inset[3, 120 - 4 - 40 - 1] == 255).all() and inset[60, 10].max() == 0


def test_every_attempt_is_in_the_video(gl, tmp_path, monkeypatch):
    """run_protocol films every attempt in order (a baseline's protocol env, standing still: two short timeouts)."""
    import hilma.eval.navload_video as navload_video
    from hilma.envs.baseline_navload import make_baseline_protocol_env
    from test_baselines import baseline_spec
    from hilma.spec.algorithm import RewardShapingSpec

    spec = baseline_spec(RewardShapingSpec())
    dom = NavLoadDomain.named("train", spec, spec.stage.task)
    suite = NavLoadSuite(name="x", goals_relative_to_load_m=((1.0, 0.0), (0.0, 1.0)), attempts_per_goal=1,
                         timeout_s=0.3)
    written = []
    real = navload_video.write_navload_video
    monkeypatch.setattr(navload_video, "write_navload_video",
                        lambda *a, **k: written.append(real(*a, **k, width=W, height=H)) or written[-1])
    out = run_protocol(partial(make_baseline_protocol_env, spec, dom), lambda obs: np.zeros((len(obs), 12), np.float32),
                       suite, "rs", "train", VideoRequest(tmp_path / "all.mp4"))
    assert out["video_attempts"] == [1, 2] and Path(out["video"]).stat().st_size > 1000
    (video,) = written
    # 0.3 s at 50 Hz: 16 rows (the start and 15 steps), every other one drawn and the last, then 1.5 s held
    assert video.clip_frames == (9 + 38, 9 + 38)
    import imageio_ffmpeg

    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video.path))
    assert frames == sum(video.clip_frames)
    with pytest.raises(Exception, match="video attempt 3 is out of range: the suite has 2 attempts"):
        VideoRequest(tmp_path / "x.mp4", attempt=3).attempt_indices(2)


def test_video_attempt_out_of_range_is_one_line(tmp_path):
    out = hilma("eval", "--suite", "gazebo-like", "--policy", "pretrained:navload_base", "--video",
                tmp_path / "v.mp4", "--video-attempt", "9", "--no-track", "--artifacts", tmp_path, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip() == "--video-attempt 9: suite gazebo-like has 8 attempts; choose 1-8"
    assert not (tmp_path / "v.mp4").exists()


def test_evaluate_stage_video_field_keeps_hashes_and_maps_to_requests(tmp_path):
    from pydantic import ValidationError

    from hilma.run.jobs.navload import _video_request
    from hilma.spec.experiment import EvaluateStage

    stage = EvaluateStage(name="e", policies=("p",))
    assert stage.video == "none" and "video" not in stage.model_dump()  # default: the job hash of before
    assert EvaluateStage(name="e", policies=("p",), video="all").model_dump()["video"] == "all"
    with pytest.raises(ValidationError):
        EvaluateStage(name="e", policies=("p",), video="some")
    assert _video_request("none", tmp_path / "v.mp4") is None
    assert _video_request("first", tmp_path / "v.mp4") == VideoRequest(tmp_path / "v.mp4", attempt=1)
    assert _video_request("all", tmp_path / "v.mp4").attempt_indices(3) == [0, 1, 2]
