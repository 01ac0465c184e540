"""All cameras of a rig rendered from one pybullet world into rig.image_t.

Used in the simulator process (in-process rendering) and in the render
worker process (sim_arm.render_worker), which keeps its own copy of the
world and applies a Snapshot of the physics state before rendering.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

import rig as rigtypes

from .camera_render import CameraRenderer
from .flat_render import FlatRenderer

RENDERERS = ("flat", "tinyrenderer")


@dataclass
class Snapshot:
    """What the cameras need of the simulation at one instant."""
    cameras: list[int]        # indices of the cameras to render
    utime: int                # exposure time, µs since the epoch
    q: list[float]            # joint positions, rad
    target: list[float]       # target LED centre (NaN: none)
    led_visible: bool


def make_renderer(settings, client, camera, seed: int = 0):
    """The configured renderer: `flat` (OpenCV from the visual shapes, ~1 ms an
    image) or `tinyrenderer` (pybullet's CPU renderer, 4-30 ms; any mesh)."""
    if settings.renderer == "flat":
        return FlatRenderer(client, camera, backdrop=settings.backdrop, effects=settings.sensor, seed=seed)
    return CameraRenderer(client, camera, spot_supersample=settings.spot_supersample,
                          backdrop=settings.backdrop, effects=settings.sensor, seed=seed)


class CameraSet:
    def __init__(self, rig, world, settings):
        self.rig, self.world = rig, world
        self.target_color = [float(c) for c in rig.leds.get("target", {}).get("color", [0, 200, 0])]
        self.target_radius = float(rig.leds.get("target", {}).get("radius", 0.012))
        self.renderers = [make_renderer(settings, world.client, cam, seed=settings.seed + i)
                          for i, cam in enumerate(rig.cameras)]
        self.image_seq = [0] * len(rig.cameras)
        self.render_seconds = [0.0] * len(rig.cameras)
        self.frames = [0] * len(rig.cameras)

    def apply(self, snap: Snapshot) -> None:
        """Put a copy of the world into the snapshot's state (render worker)."""
        self.world.set_joint_positions(snap.q)
        if np.all(np.isfinite(snap.target)):
            self.world.set_target(snap.target)
        self.world.set_led_hidden(not snap.led_visible)

    def spots(self, q, led_visible: bool):
        return [(self.rig.robot.tip(q), self.rig.robot.led_radius)] if led_visible else []

    def lights(self):
        """The virtual target, added to the image as light."""
        target = self.world.target_position
        if self.world.has_target and np.all(np.isfinite(target)):
            return [(target, self.target_radius, self.target_color)]
        return []

    def render(self, i: int, utime: int, q, led_visible: bool) -> "rigtypes.image_t":
        self.world.set_led_hidden(not led_visible)
        t0 = time.perf_counter()
        img = self.renderers[i].render(self.spots(q, led_visible), self.lights())
        self.render_seconds[i] += time.perf_counter() - t0
        self.frames[i] += 1
        msg = rigtypes.image_t()
        msg.utime = utime
        msg.seq = self.image_seq[i]
        self.image_seq[i] += 1
        msg.height, msg.width = img.shape[:2]
        gray = img.ndim == 2
        msg.pixel_format = rigtypes.image_t.GRAY8 if gray else rigtypes.image_t.RGB8
        msg.row_stride = msg.width * (1 if gray else 3)
        msg.data = np.ascontiguousarray(img).tobytes()
        msg.size = len(msg.data)
        return msg
