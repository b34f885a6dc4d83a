"""Evaluation videos, task-independent: clips of recorded qpos rendered offscreen with the decorations (scene
geoms, text lines, an inset image) that a task's evaluation gives, into one MP4."""

from hilma.eval.video.camera import Camera, FixedCamera, TrackingCamera, fit_camera
from hilma.eval.video.clip import Clip, Decorations, Frame, RenderedVideo, VideoRequest
from hilma.eval.video.geoms import SceneGeom
from hilma.eval.video.render import FPS, HEIGHT, WIDTH, write_clips

__all__ = ["Camera", "Clip", "Decorations", "FPS", "FixedCamera", "Frame", "HEIGHT", "RenderedVideo", "SceneGeom",
           "TrackingCamera", "VideoRequest", "WIDTH", "fit_camera", "write_clips"]
