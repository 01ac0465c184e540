"""Render a configured camera (OpenCV pinhole, rigcommon.kinematics.Camera)
with pybullet's CPU renderer (ER_TINY_RENDERER), pixel-exact with
Camera.project: pixel (u, v) of the image has its centre at the projection u, v.

The view and projection matrices are the simulator's (sim_arm.camera_render),
so calibration images and rig images share one OpenCV → OpenGL mapping.

Anti-aliasing: render `supersample`× larger with fx·s, cx' = s (cx + 0.5) - 0.5
and average s×s blocks: the result is the area-sampled image of the camera.
Distortion is not rendered (the configured cameras have none); render_image
refuses a distorted camera rather than producing wrong pixels.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

# One OpenCV → OpenGL mapping for the whole rig: the simulator's.
from .camera_render import projection_matrix, view_matrix


def render_image(client: int, camera, supersample: int = 1, flat: bool = False,
                 background=None) -> np.ndarray:
    """H×W×3 uint8 RGB image of the current scene seen by `camera`. `flat`:
    ambient light only (an emitting LED has no shading); `background`: RGB
    of the empty space (the renderer's is white), applied before averaging."""
    if np.any(np.asarray(camera.distortion) != 0):
        raise ValueError(f"camera {camera.name}: render_image does not model lens distortion")
    s = int(supersample)
    w, h = camera.width * s, camera.height * s
    proj = projection_matrix(camera, near=0.05, far=20.0, scale=s)
    view = view_matrix(camera)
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
