"""Rendering a configured camera (rigcommon.kinematics.Camera) with pybullet.

The view and projection matrices reproduce the camera model exactly, so
that a rendered point lands on Camera.project of it (distortion aside):
* view: OpenCV camera frame (x right, y down, z forward) to OpenGL eye
  frame (x right, y up, z backward) is diag(1, -1, -1).
* projection: the model's pixel centres are at integer (u, v). pybullet
  returns rows top-down (v = 0 first). TinyRenderer covers a pixel when its
  sample point, window x = i and window y = H - 1 - r (a corner, not the
  centre of the pixel), is inside a triangle; the principal point offsets
  (z column of the matrix) are chosen so that this sample lands on the
  model's pixel centre. Measured: with the textbook half-pixel form a
  rendered disc sits (+0.5, -0.5) px off the model projection.
Matrices go to pybullet as column-major 16-float lists.

The LED must look emissive: lighting is flat (ambient 1, no diffuse or
specular, no shadows), so a sphere renders as a uniform disc whose centroid
is the projection of its centre. TinyRenderer does not anti-alias; a binary
disc of 2–4 px radius has a centroid quantisation error of up to ~0.3 px.
So the small windows around the LEDs ("spots") are re-rendered at k× the
resolution and box-filtered down (adaptive supersampling: the pixels there
are what a k× supersampled render gives, ~0.25 ms per spot against ~4 ms
for the frame; supersampling the whole frame 2× costs ~25 ms).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

CV_TO_GL = np.diag([1.0, -1.0, -1.0])


def view_matrix(camera) -> list[float]:
    m = np.eye(4)
    m[:3, :3] = CV_TO_GL @ camera.rotation
    m[:3, 3] = CV_TO_GL @ camera.translation
    return m.flatten(order="F").tolist()


def projection_matrix(camera, near: float = 0.05, far: float = 10.0, scale: int = 1) -> list[float]:
    """OpenGL projection of the pinhole model; `scale` for a k× supersampled render."""
    w, h = camera.width * scale, camera.height * scale
    fx, fy = camera.fx * scale, camera.fy * scale
    # Pixel centre (u + 0.5) at k× scale: u_k + 0.5 = k (u + 0.5).
    cx, cy = (camera.cx + 0.5) * scale - 0.5, (camera.cy + 0.5) * scale - 0.5
    p = np.zeros((4, 4))
    p[0, 0] = 2 * fx / w
    # TinyRenderer samples pixel column i at window x = i and row r at
    # window y = H - 1 - r (not at +0.5): measured, see the module docstring.
    p[0, 2] = 1 - 2 * cx / w
    p[1, 1] = 2 * fy / h
    p[1, 2] = 2 * (cy + 1) / h - 1
    p[2, 2] = -(far + near) / (far - near)
    p[2, 3] = -2 * far * near / (far - near)
    p[3, 2] = -1.0
    return p.flatten(order="F").tolist()


@dataclass
class SensorEffects:
    """Optional image degradations (all off by default)."""
    noise_sigma: float = 0.0     # Gaussian noise, grey levels
    blur_sigma: float = 0.0      # Gaussian blur, px
    exposure: float = 1.0        # gain on the linear intensity

    @classmethod
    def from_config(cls, cfg: dict | None) -> "SensorEffects":
        cfg = cfg or {}
        return cls(noise_sigma=float(cfg.get("noise_sigma", 0.0)),
                   blur_sigma=float(cfg.get("blur_sigma", 0.0)),
                   exposure=float(cfg.get("exposure", 1.0)))

    @property
    def active(self) -> bool:
        return self.noise_sigma > 0 or self.blur_sigma > 0 or self.exposure != 1.0


def _gaussian_kernel(sigma: float) -> np.ndarray:
    radius = max(1, int(np.ceil(3 * sigma)))
    x = np.arange(-radius, radius + 1, dtype=float)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def gaussian_blur(img: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur of an H×W×C float image (edges replicated)."""
    k = _gaussian_kernel(sigma)
    r = len(k) // 2
    out = np.pad(img, ((r, r), (0, 0), (0, 0)), mode="edge")
    out = sum(k[i] * out[i:i + img.shape[0]] for i in range(len(k)))
    out = np.pad(out, ((0, 0), (r, r), (0, 0)), mode="edge")
    return sum(k[i] * out[:, i:i + img.shape[1]] for i in range(len(k)))


def apply_effects(rgb: np.ndarray, effects: SensorEffects, rng: np.random.Generator) -> np.ndarray:
    img = rgb.astype(np.float32)
    if effects.blur_sigma > 0:
        img = gaussian_blur(img, effects.blur_sigma)
    if effects.exposure != 1.0:
        img = img * effects.exposure
    if effects.noise_sigma > 0:
        img = img + rng.normal(0.0, effects.noise_sigma, img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """ITU-R BT.601 luma, as OpenCV's RGB2GRAY."""
    gray = rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114
    return np.clip(np.rint(gray), 0, 255).astype(np.uint8)


class Renderer:
    """What every renderer shares: sensor effects, and the camera's pixel format."""
    camera = None
    effects: SensorEffects
    rng: np.random.Generator

    def render_rgb(self, spots=(), lights=()) -> np.ndarray:
        raise NotImplementedError

    def finish(self, rgb: np.ndarray) -> np.ndarray:
        return apply_effects(rgb, self.effects, self.rng) if self.effects.active else rgb

    def render(self, spots=(), lights=()) -> np.ndarray:
        """The image in the camera's configured pixel format (H×W×3 or H×W)."""
        rgb = self.render_rgb(spots, lights)
        return to_gray(rgb) if self.camera.pixel_format == "GRAY8" else rgb


class CameraRenderer(Renderer):
    """Renders one configured camera from a pybullet client with TinyRenderer."""

    def __init__(self, client, camera, supersample: int = 1, spot_supersample: int = 4,
                 effects: SensorEffects | None = None, seed: int = 0,
                 near: float = 0.05, far: float = 10.0, backdrop=(20, 20, 20)):
        self.client, self.camera = client, camera
        self.backdrop = np.asarray(backdrop, dtype=np.uint8)
        self.supersample = max(1, int(supersample))
        self.spot_supersample = max(1, int(spot_supersample))
        self.effects = effects or SensorEffects()
        self.rng = np.random.default_rng(seed)
        self.near, self.far = near, far
        self.view = view_matrix(camera)
        self.projection = projection_matrix(camera, near, far, self.supersample)

    def _render(self, camera, projection, scale: int) -> np.ndarray:
        c = self.client
        w, h = camera.width * scale, camera.height * scale
        _, _, pixels, _, mask = c.getCameraImage(
            w, h, viewMatrix=self.view, projectionMatrix=projection,
            renderer=c.ER_TINY_RENDERER, shadow=0,
            lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0)
        rgb = np.asarray(pixels, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        rgb[np.asarray(mask).reshape(h, w) < 0] = self.backdrop   # a dark lab backdrop, not white
        if scale > 1:
            rgb = np.rint(rgb.reshape(camera.height, scale, camera.width, scale, 3)
                          .mean(axis=(1, 3))).astype(np.uint8)
        return rgb

    def spot_window(self, point, radius: float, margin: int = 2):
        """Pixel window (u0, v0, u1, v1), end exclusive, holding a sphere's image; None if unseen."""
        cam = self.camera
        depth = cam.to_camera(point)[2]
        if depth <= self.near:
            return None
        u, v = cam.project(point)
        r = int(math.ceil(radius * max(cam.fx, cam.fy) / depth)) + margin
        u0, v0 = max(0, int(round(u)) - r), max(0, int(round(v)) - r)
        u1, v1 = min(cam.width, int(round(u)) + r + 1), min(cam.height, int(round(v)) + r + 1)
        return (u0, v0, u1, v1) if u0 < u1 and v0 < v1 else None

    def add_light(self, rgb: np.ndarray, point, radius: float, color, n: int = 8) -> None:
        """Adds the light of a sphere (a virtual LED) to the image: its disk of
        radius f·r/z around the model projection of its centre, anti-aliased by
        n×n supersampling, times its colour. (A sphere's image is an ellipse whose
        centre lies within ~1e-3 px of that projection at the rig's distances.)"""
        window = self.spot_window(point, radius)
        if window is None:
            return
        cam = self.camera
        u, v = cam.project(point)
        r_px = radius * 0.5 * (cam.fx + cam.fy) / cam.to_camera(point)[2]
        u0, v0, u1, v1 = window
        offsets = (np.arange(n) + 0.5) / n - 0.5
        xs = (np.arange(u0, u1)[:, None] + offsets[None, :]).ravel()
        ys = (np.arange(v0, v1)[:, None] + offsets[None, :]).ravel()
        inside = ((xs[None, :] - u) ** 2 + (ys[:, None] - v) ** 2) <= r_px * r_px
        coverage = inside.reshape(v1 - v0, n, u1 - u0, n).mean(axis=(1, 3))
        patch = rgb[v0:v1, u0:u1].astype(float) + coverage[..., None] * np.asarray(color, float)
        rgb[v0:v1, u0:u1] = np.clip(np.rint(patch), 0, 255).astype(np.uint8)

    def render_rgb(self, spots=(), lights=()) -> np.ndarray:
        """H×W×3 uint8 RGB image, rows top-down (v = 0 first). `spots` is a list of
        (world centre, radius m) of small bright objects to anti-alias; `lights`
        (world centre, radius m, RGB) of virtual LEDs added as light."""
        cam = self.camera
        rgb = self._render(cam, self.projection, self.supersample)
        k = self.spot_supersample
        if k > self.supersample:
            for point, radius in spots:
                window = self.spot_window(point, radius)
                if window is None:
                    continue
                u0, v0, u1, v1 = window
                sub = dataclasses.replace(cam, width=u1 - u0, height=v1 - v0,
                                          cx=cam.cx - u0, cy=cam.cy - v0)
                rgb[v0:v1, u0:u1] = self._render(sub, projection_matrix(sub, self.near, self.far, k), k)
        for point, radius, color in lights:
            self.add_light(rgb, point, radius, color)
        return self.finish(rgb)
