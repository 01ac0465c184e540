"""A flat-lit camera image drawn from the bodies' visual shapes with OpenCV.

The rig's scene is what TinyRenderer draws with ambient light 1 and no
diffuse, specular or shadow: every visual shape (box, cylinder, sphere) is
a silhouette of one colour. A convex solid's silhouette under a pinhole is
the convex hull of its projected outline, so each shape is filled as one
convex polygon (cv2.fillConvexPoly, 1/16 px vertices), nearest last
(painter's order by the depth of the shape's centre: the rig's shapes do
not interpenetrate across the image in a way that order gets wrong).
Spheres (the LEDs) are discs anti-aliased by n×n coverage, centred on the
model projection of their centre, so their centroid is the camera model's.

Cost: ~0.3 ms per 320×240 image against 4–30 ms for TinyRenderer on this
machine class (bench/bench_sim.py), which is what lets two cameras at 30 Hz
leave the physics and the CAN service their core. Shapes are read from
pybullet every frame (getVisualShapeData, getLinkStates), so the URDF stays
the one description of the geometry and a colour change (a dark LED) shows.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from .camera_render import Renderer, SensorEffects

cv2.setNumThreads(1)               # small polygons: a thread pool only adds wake-ups

SHIFT = 4                          # fillConvexPoly fixed point: 1/16 px
CIRCLE_POINTS = 24                 # outline points per cylinder end / sphere ring
_ANGLES = np.linspace(0.0, 2 * math.pi, CIRCLE_POINTS, endpoint=False)
_BOX_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def shape_outline(geometry: int, dims, client) -> np.ndarray | None:
    """Points in the shape's own frame whose projected hull is its silhouette."""
    if geometry == client.GEOM_BOX:
        return _BOX_CORNERS * np.asarray(dims[:3], float)
    if geometry in (client.GEOM_CYLINDER, client.GEOM_CAPSULE):
        length, radius = float(dims[0]), float(dims[1])
        ring = np.stack([radius * np.cos(_ANGLES), radius * np.sin(_ANGLES), np.zeros_like(_ANGLES)], 1)
        ends = [ring + [0, 0, -length / 2], ring + [0, 0, length / 2]]
        if geometry == client.GEOM_CAPSULE:     # hemispherical caps: the hull of three rings each
            ends += [ring * 0.7 + [0, 0, s * (length / 2 + 0.7 * radius)] for s in (-1, 1)]
        return np.concatenate(ends)
    return None


class FlatRenderer(Renderer):
    """The flat-lit scene from the visual shapes (interface of camera_render.Renderer)."""

    def __init__(self, client, camera, spot_supersample: int = 16, effects: SensorEffects | None = None,
                 seed: int = 0, near: float = 0.05, far: float = 10.0, backdrop=(20, 20, 20),
                 supersample: int = 1):
        del supersample, far                       # accepted for interface parity
        self.client, self.camera = client, camera
        self.backdrop = np.asarray(backdrop, dtype=np.uint8)
        self.samples = max(2, int(spot_supersample))
        self.effects = effects or SensorEffects()
        self.rng = np.random.default_rng(seed)
        self.near = near
        self._background = np.tile(self.backdrop, (camera.height, camera.width, 1))
        self._outlines: dict = {}
        self.distorted = bool(np.any(np.asarray(camera.distortion) != 0))

    # ------------------------------------------------------------ scene
    def _shapes(self):
        """(world 4×4 pose, geometry, dims, rgb) of every visual shape in the client."""
        c = self.client
        out = []
        for b in range(c.getNumBodies()):
            body = c.getBodyUniqueId(b)
            shapes = c.getVisualShapeData(body)
            if not shapes:
                continue
            links = sorted({s[1] for s in shapes if s[1] >= 0})
            frames = {}
            if links:
                for link, st in zip(links, c.getLinkStates(body, links, computeForwardKinematics=True)):
                    frames[link] = (np.asarray(st[4]), _quat_matrix(st[5]))
            if any(s[1] < 0 for s in shapes):
                pos, orn = c.getBasePositionAndOrientation(body)
                dyn = c.getDynamicsInfo(body, -1)     # the base pose is its inertial frame's
                r_in = _quat_matrix(dyn[4])
                rot = _quat_matrix(orn) @ r_in.T
                frames[-1] = (np.asarray(pos) - rot @ np.asarray(dyn[3]), rot)
            for s in shapes:
                p_link, r_link = frames[s[1]]
                rot = r_link @ _quat_matrix(s[6])
                color = np.floor(255 * np.asarray(s[7][:3]) + 1e-4).astype(np.uint8)   # as TinyRenderer
                out.append((p_link + r_link @ np.asarray(s[5]), rot, s[2], s[3], color))
        return out

    def _project(self, points: np.ndarray) -> np.ndarray:
        """N×2 pixels of N×3 world points: Camera.project, vectorised (cv2.projectPoints
        costs ~0.2 ms a call)."""
        cam = self.camera
        pc = np.atleast_2d(points) @ cam.rotation.T + cam.translation
        x, y = pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2]
        if self.distorted:
            k1, k2, p1, p2, k3 = cam.distortion
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
            x, y = (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                    y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
        return np.stack([cam.fx * x + cam.cx, cam.fy * y + cam.cy], 1)

    def _depth(self, p_world) -> float:
        return float(self.camera.rotation[2] @ p_world + self.camera.translation[2])

    # ------------------------------------------------------------ drawing
    def _fill(self, rgb, pos, rot, outline, color) -> None:
        pts = outline @ rot.T + pos
        if np.any(pts @ self.camera.rotation[2] + self.camera.translation[2] <= self.near):
            return                                # crosses the near plane: not in this rig's views
        hull = cv2.convexHull(np.rint(self._project(pts) * (1 << SHIFT)).astype(np.int32))
        cv2.fillConvexPoly(rgb, hull, tuple(int(x) for x in color), lineType=cv2.LINE_8, shift=SHIFT)

    def disc(self, rgb, centre, radius: float, color, add: bool = False) -> None:
        """A sphere's image: the disc f·r/z around the projection of its centre,
        n×n supersampled coverage; blended over the image (add=True: light added)."""
        depth = self._depth(centre)
        if depth <= self.near:
            return
        cam = self.camera
        u, v = self._project(np.asarray(centre, float))[0]
        r_px = radius * 0.5 * (cam.fx + cam.fy) / depth
        m = int(math.ceil(r_px)) + 2
        u0, v0 = max(0, int(round(u)) - m), max(0, int(round(v)) - m)
        u1, v1 = min(cam.width, int(round(u)) + m + 1), min(cam.height, int(round(v)) + m + 1)
        if u0 >= u1 or v0 >= v1:
            return
        n = self.samples
        offsets = (np.arange(n) + 0.5) / n - 0.5
        xs = (np.arange(u0, u1)[:, None] + offsets[None, :]).ravel()
        ys = (np.arange(v0, v1)[:, None] + offsets[None, :]).ravel()
        inside = ((xs[None, :] - u) ** 2 + (ys[:, None] - v) ** 2) <= r_px * r_px
        cover = inside.reshape(v1 - v0, n, u1 - u0, n).mean(axis=(1, 3))[..., None]
        patch = rgb[v0:v1, u0:u1].astype(float)
        color = np.asarray(color, float)
        patch = patch + cover * color if add else patch * (1 - cover) + cover * color
        rgb[v0:v1, u0:u1] = np.clip(np.rint(patch), 0, 255).astype(np.uint8)

    def render_rgb(self, spots=(), lights=()) -> np.ndarray:
        """H×W×3 uint8 RGB, rows top-down. `spots` is ignored (every sphere is
        anti-aliased); `lights` (centre, radius, RGB) are added as light."""
        del spots
        cam = self.camera
        rgb = self._background.copy()
        drawn = []
        for pos, rot, geometry, dims, color in self._shapes():
            drawn.append((self._depth(pos), pos, rot, geometry, dims, color))
        drawn.sort(key=lambda s: -s[0])           # far first
        for _, pos, rot, geometry, dims, color in drawn:
            if geometry == self.client.GEOM_SPHERE:
                self.disc(rgb, pos, float(dims[0]), color)
                continue
            key = (geometry, tuple(dims))
            if key not in self._outlines:
                self._outlines[key] = shape_outline(geometry, dims, self.client)
            outline = self._outlines[key]
            if outline is not None:
                self._fill(rgb, pos, rot, outline, color)
        for point, radius, color in lights:
            self.disc(rgb, point, radius, color, add=True)
        return self.finish(rgb)
