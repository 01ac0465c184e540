"""Rendered LED frames for the vision_proc process tests: pybullet spheres in
the LED colours, seen by the rig's configured cameras, as image_t messages."""
from __future__ import annotations

import pybullet as p

import rig  # (generated LCM types)
from sim_arm import offline_render


class LedScene:
    def __init__(self, rig_cfg, led_radius: float = 0.012):
        self.rig = rig_cfg
        self.client = p.connect(p.DIRECT)
        leds = rig_cfg.leds
        self.ee = offline_render.add_sphere(self.client, [0, 0.5, 0], led_radius, leds["end_effector"]["color"])
        self.target = None
        if "target" in leds:
            self.target = offline_render.add_sphere(self.client, [0, 0.6, 0], led_radius, leds["target"]["color"])

    def close(self):
        p.disconnect(self.client)

    def place(self, ee_xyz, target_xyz=None, ee_visible=True):
        far = [0, 0, -50]  # hidden: far outside every view
        p.resetBasePositionAndOrientation(self.ee, list(ee_xyz) if ee_visible else far, [0, 0, 0, 1],
                                          physicsClientId=self.client)
        if self.target is not None and target_xyz is not None:
            p.resetBasePositionAndOrientation(self.target, list(target_xyz), [0, 0, 0, 1],
                                              physicsClientId=self.client)

    def image(self, camera, utime: int, seq: int, supersample: int = 4) -> "rig.image_t":
        rgb = offline_render.render_image(self.client, camera, supersample=supersample, flat=True,
                                          background=(28, 28, 32))
        msg = rig.image_t()
        msg.utime, msg.seq = int(utime), int(seq)
        msg.height, msg.width = rgb.shape[:2]
        msg.row_stride = msg.width * 3
        msg.pixel_format = rig.image_t.RGB8
        msg.data = rgb.tobytes()
        msg.size = len(msg.data)
        return msg
