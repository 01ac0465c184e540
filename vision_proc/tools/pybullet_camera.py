"""Render a configured camera (OpenCV pinhole, rigcommon.kinematics.Camera)
with pybullet's CPU renderer (ER_TINY_RENDERER), pixel-exact with
Camera.project: pixel (u, v) of the image has its centre at the projection u, v.

OpenCV camera frame: x right, y down, z forward. OpenGL eye frame: x right,
y up, z backward, so view = diag(1, -1, -1, 1) · [R t]. TinyRenderer samples
pixel column i at viewport x = i and row r (rows returned top first) at
viewport y = H - 1 - r (measured: a centred mapping is off by half a pixel),
so for pixel centres at the projection u, v:
    x_ndc = 2 u / W - 1,   y_ndc = 1 - 2 (v + 1) / H.
pybullet takes both matrices as 16 floats in column-major order.

Anti-aliasing: render `supersample`× larger with fx·s, cx' = s (cx + 0.5) - 0.5
and average s×s blocks: the result is the area-sampled image of the camera.
Distortion is not rendered (the configured cameras have none); render_image
refuses a distorted camera rather than producing wrong pixels.
"""
from __future__ import annotations

import numpy as np
import pybullet as p


def projection_matrix(fx, fy, cx, cy, width, height, near=0.05, far=20.0) -> list[float]:
    m = np.zeros((4, 4))
    m[0, 0] = 2 * fx / width
    m[0, 2] = 1 - 2 * cx / width
    m[1, 1] = 2 * fy / height
    m[1, 2] = 2 * (cy + 1) / height - 1
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2 * far * near / (far - near)
    m[3, 2] = -1
    return m.T.reshape(-1).tolist()  # column-major


def view_matrix(rotation, translation) -> list[float]:
    rt = np.eye(4)
    rt[:3, :3] = np.asarray(rotation, dtype=float)
    rt[:3, 3] = np.asarray(translation, dtype=float)
    gl = np.diag([1.0, -1.0, -1.0, 1.0]) @ rt
    return gl.T.reshape(-1).tolist()


def render_image(client: int, camera, supersample: int = 1, flat: bool = False,
                 background=None) -> np.ndarray:
    """H×W×3 uint8 RGB image of the current scene seen by `camera`. `flat`:
    ambient light only (an emitting LED has no shading); `background`: RGB
    of the empty space (the renderer's is white), applied before averaging."""
    if np.any(np.asarray(camera.distortion) != 0):
        raise ValueError(f"camera {camera.name}: render_image does not model lens distortion")
    s = int(supersample)
    w, h = camera.width * s, camera.height * s
    proj = projection_matrix(camera.fx * s, camera.fy * s, s * (camera.cx + 0.5) - 0.5,
                             s * (camera.cy + 0.5) - 0.5, w, h)
    view = view_matrix(camera.rotation, camera.translation)
    light = dict(lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0) if flat else {}
    _, _, rgba, _, seg = p.getCameraImage(w, h, viewMatrix=view, projectionMatrix=proj,
                                        renderer=p.ER_TINY_RENDERER, shadow=0,
                                        physicsClientId=client, **light)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].astype(np.float64)
    if background is not None:
        rgb[np.asarray(seg).reshape(h, w) < 0] = background
    if s > 1:
        rgb = rgb.reshape(camera.height, s, camera.width, s, 3).mean(axis=(1, 3))
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def add_sphere(client: int, position, radius: float, rgb) -> int:
    """A visual-only sphere (an LED) of the given 0-255 colour; returns its body id."""
    color = [c / 255.0 for c in rgb] + [1.0]
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=color, physicsClientId=client)
    return p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=list(position),
                             physicsClientId=client)
