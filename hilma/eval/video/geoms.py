"""Decoration geoms: shapes a task draws into the rendered scene (goal discs, markers, arrows) without being part
of the model, so that they neither collide nor change the physics that was evaluated."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Mapping, Sequence

import mujoco
import numpy as np

from hilma.errors import HilmaUserError

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]
IDENTITY: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

_TYPES = {"cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
          "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "box": mujoco.mjtGeom.mjGEOM_BOX,
          "arrow": mujoco.mjtGeom.mjGEOM_ARROW}
GeomShape = Literal["cylinder", "sphere", "capsule", "box", "arrow"]


@dataclass(frozen=True)
class SceneGeom:
    """One decoration geom in world coordinates, MuJoCo's geom conventions (`size` as in MJCF, `mat` row-major).
    With `to` set, the geom is a connector from `pos` to `to` (an arrow: `size[0]` is its shaft width). They cast
    no shadow unless `shadow`: a floor disc's shadow would darken the floor as no real object there does."""

    shape: GeomShape
    pos: Vec3
    size: Vec3
    rgba: RGBA
    mat: tuple[float, ...] = IDENTITY
    to: Vec3 | None = None
    shadow: bool = False

    @classmethod
    def disc(cls, centre_xy: tuple[float, float], radius_m: float, rgba: RGBA, z_m: float = 0.002) -> "SceneGeom":
        """A flat disc lying on the floor (a thin cylinder just above it, so the floor does not hide it)."""
        return cls("cylinder", (centre_xy[0], centre_xy[1], z_m), (radius_m, 0.001, 0.0), rgba)

    @classmethod
    def sphere(cls, pos: Vec3, radius_m: float, rgba: RGBA) -> "SceneGeom":
        return cls("sphere", pos, (radius_m, 0.0, 0.0), rgba)

    @classmethod
    def pole(cls, base_xy: tuple[float, float], height_m: float, radius_m: float, rgba: RGBA) -> "SceneGeom":
        """A vertical capsule standing on the floor."""
        half = height_m / 2
        return cls("capsule", (base_xy[0], base_xy[1], half), (radius_m, half, 0.0), rgba)

    @classmethod
    def arrow(cls, start: Vec3, end: Vec3, width_m: float, rgba: RGBA) -> "SceneGeom":
        """An arrow from `start` to `end` (a commanded heading, a velocity)."""
        return cls("arrow", start, (width_m, width_m, 0.0), rgba, to=end)


GRID_RGBA = (0.64, 0.68, 0.72, 1.0)


def floor_grid(lo_xy: tuple[float, float], hi_xy: tuple[float, float], spacing_m: float = 0.5,
               rgba: RGBA = GRID_RGBA) -> list[SceneGeom]:
    """Lines on the floor every `spacing_m` (on multiples of it) covering the rectangle lo_xy..hi_xy: a plain floor
    shows neither scale nor motion (a camera that follows the robot would show it walking on the spot)."""
    x0, y0 = (np.floor(np.asarray(lo_xy) / spacing_m) * spacing_m).tolist()
    x1, y1 = (np.ceil(np.asarray(hi_xy) / spacing_m) * spacing_m).tolist()
    half_w, z = 0.005, 0.001
    lines = [floor_strip((x, (y0 + y1) / 2), ((y1 - y0) / 2, half_w), True, z, rgba)
             for x in np.arange(x0, x1 + spacing_m / 2, spacing_m)]
    lines += [floor_strip(((x0 + x1) / 2, y), ((x1 - x0) / 2, half_w), False, z, rgba)
              for y in np.arange(y0, y1 + spacing_m / 2, spacing_m)]
    return lines


def floor_strip(centre: tuple[float, float], half: tuple[float, float], along_y: bool, z: float,
             rgba: RGBA) -> SceneGeom:
    """A flat strip on the floor: half length half[0] along y (or x), half width half[1]."""
    size = (half[1], half[0], 0.0005) if along_y else (half[0], half[1], 0.0005)
    return SceneGeom("box", (float(centre[0]), float(centre[1]), z), size, rgba)


def add_to_scene(scene: mujoco.MjvScene, geoms: Sequence[SceneGeom]) -> None:
    """Append `geoms` to a scene that update_scene has just filled (they last until the next update_scene)."""
    if scene.ngeom + len(geoms) > scene.maxgeom:
        raise HilmaUserError(f"video: {len(geoms)} decoration geoms do not fit the scene ({scene.ngeom} of "
                             f"{scene.maxgeom} geoms used)")
    for g in geoms:
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, _TYPES[g.shape], np.asarray(g.size, dtype=np.float64),
                            np.asarray(g.pos, dtype=np.float64), np.asarray(g.mat, dtype=np.float64),
                            np.asarray(g.rgba, dtype=np.float32))
        if g.to is not None:
            mujoco.mjv_connector(geom, _TYPES[g.shape], g.size[0], np.asarray(g.pos, dtype=np.float64),
                                 np.asarray(g.to, dtype=np.float64))
            if g.shape == "arrow":  # MuJoCo draws an arrow half as long as the connector's size[2] says
                geom.size[2] *= 2
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        geom.castshadow = int(g.shadow)
        geom.transparent = int(g.rgba[3] < 1.0)  # drawn after the opaque geoms, blended over them
        scene.ngeom += 1


def body_geom_colours(model: mujoco.MjModel, colours: Mapping[str, RGBA]) -> dict[int, np.ndarray]:
    """Geom id -> RGBA for every geom of the named bodies."""
    out = {}
    for name, rgba in colours.items():
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body < 0:
            raise HilmaUserError(f"video: no body {name!r} to colour in the model")
        for g in np.nonzero(model.geom_bodyid == body)[0]:
            out[int(g)] = np.asarray(rgba, dtype=np.float32)
    return out


def recolour(scene: mujoco.MjvScene, geom_colours: dict[int, np.ndarray]) -> None:
    """Give the model geoms in a filled scene the colours of `geom_colours` (geom id -> RGBA)."""
    if not geom_colours:
        return
    for k in range(scene.ngeom):
        geom = scene.geoms[k]
        if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid in geom_colours:
            geom.rgba[:] = geom_colours[geom.objid]
