"""Software rendering of GraspSynth scenes with pybullet (DIRECT + TinyRenderer).

A :class:`Scene` is a plain description (table, objects made of primitive
parts, camera, light); :class:`Renderer` owns one pybullet client per process
and turns a scene into RGB, metric depth and an instance map.  An image
depends on its scene only, not on what the process rendered before: that is
what makes generation identical for any number of worker processes.  The
table, floor and grid are built once per world and recoloured for each scene
(``changeVisualShape``); only the scene's objects are created and removed
again.  This gives the same pixels, depth and instance map as building every
scene in an empty world (tested against ``Renderer(reuse=False)``) at a
fraction of the set-up cost.

Units: metres and degrees.  The table top is the plane z = 0.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
from dataclasses import dataclass
from functools import cache
from typing import Any, Self

import numpy as np

#: Table top size (m) and the spacing of its grid lines (m): a scale cue of known size.
TABLE_SIZE = (1.2, 0.8)
TABLE_THICKNESS = 0.04
GRID_SPACING = 0.10
GRID_LINE_WIDTH = 0.004
NEAR, FAR = 0.05, 5.0

_SPECULAR = {"matte": 0.05, "glossy": 0.45, "metal": 0.9}


@dataclass(frozen=True)
class PartShape:
    """A primitive in world coordinates: ``size`` as in the catalogue but in metres,
    ``position`` (m) of its centre, ``quaternion`` (x, y, z, w), ``rgba`` in [0, 1]."""

    prim: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    specular: float


@dataclass(frozen=True)
class SceneObject:
    """One object on the table (index 0 of a scene is the target)."""

    object_type: str
    parts: tuple[PartShape, ...]


@dataclass(frozen=True)
class Camera:
    """Pinhole camera: eye and look-at points (m), vertical field of view (deg)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float


@dataclass(frozen=True)
class Light:
    """Directional light (unit vector towards the light) and shading coefficients."""

    direction: tuple[float, float, float]
    color: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float
    shadow: bool


@dataclass(frozen=True)
class Scene:
    """Everything needed to render one image."""

    objects: tuple[SceneObject, ...]
    camera: Camera
    light: Light
    table_rgba: tuple[float, float, float, float]
    grid_rgba: tuple[float, float, float, float]
    floor_rgba: tuple[float, float, float, float]
    width: int
    height: int


@dataclass(frozen=True)
class RenderResult:
    """``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 metres from the camera plane;
    ``instance`` (H, W) int16: 0 background/table, 1 target, 2.. distractors."""

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray


def axis_quaternion(axis: str, yaw: float) -> tuple[float, float, float, float]:
    """Orientation of a primitive whose long axis is ``axis`` ("x" or "z") after a yaw (rad).

    pybullet cylinders and capsules run along their local z; lying parts are
    turned 90 degrees about y first.
    """
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    qz = (0.0, 0.0, sy, cy)
    if axis == "z":
        return qz
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    qy = (0.0, s, 0.0, c)
    # Hamilton product qz * qy (rotate about y, then yaw about world z).
    x1, y1, z1, w1 = qz
    x2, y2, z2, w2 = qy
    return (
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    )


def depth_from_zbuffer(zbuf: np.ndarray, near: float = NEAR, far: float = FAR) -> np.ndarray:
    """Metric depth (m) from OpenGL's non-linear z-buffer in [0, 1]."""
    zbuf = np.asarray(zbuf, dtype=np.float64)
    depth: np.ndarray = (far * near / (far - (far - near) * zbuf)).astype(np.float32)
    return depth


def _flush_c_stdio() -> None:
    """Flush C's stdio buffers, so nothing printed from C while muted appears later."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library handle here (Windows): nothing to flush
        pass


@cache
def pybullet_module() -> Any:  # pybullet ships no type information
    """``import pybullet``, without its ``pybullet build time: …`` banner.

    pybullet prints the banner from C at import (on stderr, file descriptor 2),
    so ``--quiet`` runs would carry it; the import runs with file descriptors 1
    and 2 pointed at the null device, C's buffers flushed before they are
    restored.  A failed import still raises its ImportError.  Lazy: the data
    extra (spbench[data]); scoring and real data never render.
    """
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    _flush_c_stdio()
    saved = {}
    try:
        for fd in (1, 2):
            try:
                saved[fd] = os.dup(fd)
            except OSError:  # no such descriptor (a detached process): nothing is printed there anyway
                pass
        with open(os.devnull, "w") as null:
            for fd in saved:
                os.dup2(null.fileno(), fd)
            try:
                import pybullet  # lazy: the data extra (spbench[data]); scoring and real data never render
            finally:
                _flush_c_stdio()
                for fd, copy in saved.items():
                    os.dup2(copy, fd)
    finally:
        for copy in saved.values():
            os.close(copy)
    return pybullet


class Renderer:
    """One pybullet DIRECT client; not shareable between processes.

    ``reuse`` keeps the environment bodies between renders (the world is
    reset every ``reset_every`` renders anyway, so visual shapes created for
    objects do not pile up); ``reuse=False`` builds each scene in an empty
    world, the reference the reuse path is tested against.
    """

    def __init__(self, reuse: bool = True, reset_every: int = 256) -> None:
        p = pybullet_module()
        self._p = p
        self._client = p.connect(p.DIRECT)
        self._reuse = reuse
        self._reset_every = max(1, int(reset_every))
        self._env: tuple[int, int, int, int] | None = None  # table, floor, grid body ids, grid links
        self._renders = 0

    def close(self) -> None:
        if self._p.isConnected(physicsClientId=self._client):
            self._p.disconnect(physicsClientId=self._client)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ shapes
    def _visual(
        self, prim: str, size: tuple[float, ...], rgba: tuple[float, float, float, float], specular: float
    ) -> int:
        p, cid = self._p, self._client
        spec = [specular] * 3
        if prim == "box":
            return int(
                p.createVisualShape(
                    p.GEOM_BOX,
                    halfExtents=[s / 2 for s in size],
                    rgbaColor=rgba,
                    specularColor=spec,
                    physicsClientId=cid,
                )
            )
        if prim == "sphere":
            return int(
                p.createVisualShape(
                    p.GEOM_SPHERE, radius=size[0] / 2, rgbaColor=rgba, specularColor=spec, physicsClientId=cid
                )
            )
        kind = p.GEOM_CYLINDER if prim == "cylinder" else p.GEOM_CAPSULE
        return int(
            p.createVisualShape(
                kind, radius=size[0] / 2, length=size[1], rgbaColor=rgba, specularColor=spec, physicsClientId=cid
            )
        )

    def _body(self, parts: tuple[PartShape, ...]) -> int:
        """One multi-body per object: the first part is the base, the others fixed links,
        so the segmentation map gives one id per object."""
        p, cid = self._p, self._client
        base = parts[0]
        links = parts[1:]
        vis = [self._visual(q.prim, q.size, q.rgba, q.specular) for q in links]
        return int(
            p.createMultiBody(
                baseMass=0,
                baseCollisionShapeIndex=-1,
                baseVisualShapeIndex=self._visual(base.prim, base.size, base.rgba, base.specular),
                basePosition=base.position,
                baseOrientation=base.quaternion,
                linkMasses=[0] * len(links),
                linkCollisionShapeIndices=[-1] * len(links),
                linkVisualShapeIndices=vis,
                linkPositions=[_relative(base, q)[0] for q in links],
                linkOrientations=[_relative(base, q)[1] for q in links],
                linkInertialFramePositions=[[0, 0, 0]] * len(links),
                linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(links),
                linkParentIndices=[0] * len(links),
                linkJointTypes=[p.JOINT_FIXED] * len(links),
                linkJointAxis=[[0, 0, 1]] * len(links),
                physicsClientId=cid,
            )
        )

    def _environment(self, scene: Scene) -> tuple[int, int, int, int]:
        """Table top, floor and grid of ``scene`` as new bodies: (table, floor, grid, grid links)."""
        tx, ty = TABLE_SIZE
        top = PartShape(
            "box", (tx, ty, TABLE_THICKNESS), (0.0, 0.0, -TABLE_THICKNESS / 2), (0, 0, 0, 1), scene.table_rgba, 0.1
        )
        table_id = self._body((top,))
        floor = PartShape("box", (8.0, 8.0, 0.02), (0.0, 0.0, -0.75), (0, 0, 0, 1), scene.floor_rgba, 0.0)
        floor_id = self._body((floor,))
        # Grid lines 10 cm apart on the table top (one body, many links): the scale cue.
        lines = []
        for x in np.arange(-tx / 2 + GRID_SPACING, tx / 2 - 1e-9, GRID_SPACING):
            lines.append(
                PartShape(
                    "box", (GRID_LINE_WIDTH, ty, 0.0004), (float(x), 0.0, 0.0002), (0, 0, 0, 1), scene.grid_rgba, 0.0
                )
            )
        for y in np.arange(-ty / 2 + GRID_SPACING, ty / 2 - 1e-9, GRID_SPACING):
            lines.append(
                PartShape(
                    "box", (tx, GRID_LINE_WIDTH, 0.0004), (0.0, float(y), 0.0002), (0, 0, 0, 1), scene.grid_rgba, 0.0
                )
            )
        return table_id, floor_id, self._body(tuple(lines)), len(lines) - 1

    def _prepare_environment(self, scene: Scene) -> None:
        """An environment coloured for ``scene``: recoloured if kept, else a fresh world."""
        p, cid = self._p, self._client
        if not self._reuse or self._env is None or self._renders % self._reset_every == 0:
            p.resetSimulation(physicsClientId=cid)
            self._env = self._environment(scene)
            return
        table, floor, grid, n_links = self._env
        p.changeVisualShape(table, -1, rgbaColor=scene.table_rgba, physicsClientId=cid)
        p.changeVisualShape(floor, -1, rgbaColor=scene.floor_rgba, physicsClientId=cid)
        for link in range(-1, n_links):
            p.changeVisualShape(grid, link, rgbaColor=scene.grid_rgba, physicsClientId=cid)

    # ------------------------------------------------------------------ render
    def render(self, scene: Scene) -> RenderResult:
        """Render ``scene`` (same result as from an empty world)."""
        p, cid = self._p, self._client
        self._prepare_environment(scene)
        self._renders += 1
        ids = [self._body(o.parts) for o in scene.objects]
        try:
            return self._capture(scene, ids)
        finally:
            if self._reuse:
                for body in ids:
                    p.removeBody(body, physicsClientId=cid)

    def _capture(self, scene: Scene, ids: list[int]) -> RenderResult:
        p, cid = self._p, self._client
        cam = scene.camera
        view = p.computeViewMatrix(cam.eye, cam.target, [0, 0, 1], physicsClientId=cid)
        proj = p.computeProjectionMatrixFOV(cam.fov_deg, scene.width / scene.height, NEAR, FAR, physicsClientId=cid)
        light = scene.light
        _, _, rgba, zbuf, seg = p.getCameraImage(
            scene.width,
            scene.height,
            view,
            proj,
            renderer=p.ER_TINY_RENDERER,
            lightDirection=light.direction,
            lightColor=light.color,
            lightDistance=2.0,
            shadow=int(light.shadow),
            lightAmbientCoeff=light.ambient,
            lightDiffuseCoeff=light.diffuse,
            lightSpecularCoeff=light.specular,
            physicsClientId=cid,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(scene.height, scene.width, 4)[..., :3].copy()
        depth = depth_from_zbuffer(np.asarray(zbuf).reshape(scene.height, scene.width))
        seg = np.asarray(seg, dtype=np.int64).reshape(scene.height, scene.width)
        instance = np.zeros(seg.shape, dtype=np.int16)
        for k, body in enumerate(ids):
            instance[seg == body] = k + 1
        return RenderResult(rgb, depth, instance)


def _relative(base: PartShape, part: PartShape) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Pose of ``part`` in the frame of ``base`` (both given in world coordinates)."""
    p = pybullet_module()
    inv_pos, inv_orn = p.invertTransform(base.position, base.quaternion)
    position, orientation = p.multiplyTransforms(inv_pos, inv_orn, part.position, part.quaternion)
    return (float(position[0]), float(position[1]), float(position[2])), (
        float(orientation[0]),
        float(orientation[1]),
        float(orientation[2]),
        float(orientation[3]),
    )


def specular_of(material: str) -> float:
    """Specular intensity in [0, 1] for a catalogue material name."""
    return _SPECULAR[material]
