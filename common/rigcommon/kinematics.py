"""Forward kinematics, analytic Jacobians and camera models of both robots,
and the joint description they share with the rest of the rig.

Data classes and maths only: rigcommon.config builds them from the YAML files.
Mirrors common/cpp (C++); tests/vectors/kinematics.json proves them equal.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


# Standard DH of seed 1 Eq. (1): a = 0, twists below, d = [d1, 0, d3, 0, d5, 0, d7].
POWERCUBE7_ALPHA = (math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2,
                    math.pi / 2, -math.pi / 2, 0.0)


@dataclass(frozen=True)
class Joint:
    name: str
    module_id: int
    min: float            # rad
    max: float            # rad
    max_velocity: float   # rad/s
    max_acceleration: float  # rad/s²
    max_current: float    # A
    torque_constant: float   # N·m/A
    mass: float = 0.0     # kg (powercube7 links)
    viscous_friction: float = 0.0  # N·m·s/rad


def dh_transform(alpha: float, d: float, theta: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, 0.0],
                     [st, ct * ca, -ct * sa, 0.0],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


@dataclass
class PowerCube7:
    d1: float
    d3: float
    d5: float
    d7: float
    led_offset: np.ndarray
    joints: list[Joint]
    home: np.ndarray        # rad
    led_radius: float = 0.012
    n_active = 6            # joint 7 rolls about the tool axis and is held

    @property
    def dh_d(self) -> tuple[float, ...]:
        return (self.d1, 0.0, self.d3, 0.0, self.d5, 0.0, self.d7)

    def frames(self, q) -> list[np.ndarray]:
        """Base-to-frame transforms T_0 .. T_7 (T_0 = identity)."""
        q = np.asarray(q, dtype=float)
        out = [np.eye(4)]
        for i in range(7):
            out.append(out[-1] @ dh_transform(POWERCUBE7_ALPHA[i], self.dh_d[i], q[i]))
        return out

    def tip(self, q) -> np.ndarray:
        """End-effector LED centre, world frame, m."""
        t = self.frames(_pad7(q))[-1]
        return t[:3, 3] + t[:3, :3] @ self.led_offset

    def jacobian(self, q) -> np.ndarray:
        """3×6 position Jacobian of tip() with respect to joints 1..6."""
        frames = self.frames(_pad7(q))
        p = self.tip(q)
        jac = np.zeros((3, 6))
        for i in range(6):
            z = frames[i][:3, 2]
            jac[:, i] = np.cross(z, p - frames[i][:3, 3])
        return jac


def _pad7(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q if q.size == 7 else np.concatenate([q, np.zeros(7 - q.size)])


@dataclass
class Vertical2:
    """Two links in the world x–z plane, gravity along -z, relative joint angles."""
    l1: float
    l2: float
    gravity: float
    masses: tuple[float, float]
    coms: tuple[float, float]
    inertias: tuple[float, float]
    joints: list[Joint]
    elbow: str = "up"
    led_radius: float = 0.008
    n_active = 2

    def tip_plane(self, q) -> np.ndarray:
        """(x, z) of the tip in the arm's plane, m."""
        q1, q2 = float(q[0]), float(q[1])
        return np.array([self.l1 * math.cos(q1) + self.l2 * math.cos(q1 + q2),
                         self.l1 * math.sin(q1) + self.l2 * math.sin(q1 + q2)])

    def tip(self, q) -> np.ndarray:
        x, z = self.tip_plane(q)
        return np.array([x, 0.0, z])

    def jacobian(self, q) -> np.ndarray:
        """2×2 Jacobian of tip_plane()."""
        return self.jacobian_with_lengths(q, self.l1, self.l2)

    @staticmethod
    def jacobian_with_lengths(q, l1: float, l2: float) -> np.ndarray:
        q1, q2 = float(q[0]), float(q[1])
        s1, c1 = math.sin(q1), math.cos(q1)
        s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
        return np.array([[-l1 * s1 - l2 * s12, -l2 * s12],
                         [l1 * c1 + l2 * c12, l2 * c12]])

    def gravity_torque(self, q) -> np.ndarray:
        """G(q), N·m: the torque that holds the arm still."""
        q1, q2 = float(q[0]), float(q[1])
        (m1, m2), (lc1, lc2), g = self.masses, self.coms, self.gravity
        return np.array([g * ((m1 * lc1 + m2 * self.l1) * math.cos(q1) + m2 * lc2 * math.cos(q1 + q2)),
                         g * m2 * lc2 * math.cos(q1 + q2)])

    def inverse(self, x: float, z: float) -> np.ndarray:
        """Joint angles putting the tip at (x, z); elbow branch from config."""
        c2 = (x * x + z * z - self.l1 ** 2 - self.l2 ** 2) / (2 * self.l1 * self.l2)
        if not -1.0 <= c2 <= 1.0:
            raise ValueError(f"({x:.3f}, {z:.3f}) m is out of reach")
        q2 = math.acos(c2) * (-1.0 if self.elbow == "up" else 1.0)
        q1 = math.atan2(z, x) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2))
        return np.array([q1, q2])


def rotation_from_rvec(rvec) -> np.ndarray:
    """Rodrigues vector to rotation matrix (as cv::Rodrigues)."""
    r = np.asarray(rvec, dtype=float)
    theta = float(np.linalg.norm(r))
    if theta < 1e-15:
        return np.eye(3)
    k = r / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * kx @ kx


def look_at(position, target, up) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (R, t) for a camera at `position` looking at `target`;
    `up` is the world direction that appears towards the top of the image."""
    pos = np.asarray(position, dtype=float)
    z = np.asarray(target, dtype=float) - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera 'up' is parallel to the optical axis")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.vstack([x, y, z])
    return rot, -rot @ pos


@dataclass
class Camera:
    name: str
    channel: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: np.ndarray   # k1 k2 p1 p2 k3
    rotation: np.ndarray     # world → camera
    translation: np.ndarray  # x_cam = R x_world + t
    rate_hz: float = 30.0
    pixel_format: str = "RGB8"

    @property
    def position(self) -> np.ndarray:
        """Optical centre in the world frame."""
        return -self.rotation.T @ self.translation

    def to_camera(self, p_world) -> np.ndarray:
        return self.rotation @ np.asarray(p_world, dtype=float) + self.translation

    def _distort(self, x: float, y: float) -> tuple[float, float, np.ndarray]:
        k1, k2, p1, p2, k3 = self.distortion
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        dradial = k1 + 2 * k2 * r2 + 3 * k3 * r2 * r2   # d(radial)/d(r2)
        jac = np.array([
            [radial + x * dradial * 2 * x + 2 * p1 * y + 6 * p2 * x, x * dradial * 2 * y + 2 * p1 * x + 2 * p2 * y],
            [y * dradial * 2 * x + 2 * p1 * x + 2 * p2 * y, radial + y * dradial * 2 * y + 6 * p1 * y + 2 * p2 * x],
        ])
        return xd, yd, jac

    def project(self, p_world) -> np.ndarray:
        """Pixel (u, v) of a world point (OpenCV pinhole + distortion)."""
        pc = self.to_camera(p_world)
        xd, yd, _ = self._distort(pc[0] / pc[2], pc[1] / pc[2])
        return np.array([self.fx * xd + self.cx, self.fy * yd + self.cy])

    def project_jacobian(self, p_world) -> np.ndarray:
        """2×3 Jacobian of project() with respect to the world point."""
        pc = self.to_camera(p_world)
        x, y, z = pc
        _, _, jd = self._distort(x / z, y / z)
        dn = np.array([[1 / z, 0, -x / (z * z)], [0, 1 / z, -y / (z * z)]])
        return np.diag([self.fx, self.fy]) @ jd @ dn @ self.rotation

    def point_on_plane(self, pixel, plane_normal=(0, 1, 0), plane_offset: float = 0.0) -> np.ndarray:
        """World point where the ray through a pixel meets the plane n·x = offset
        (distortion ignored: the rig's cameras have none)."""
        ray = self.rotation.T @ np.array([(pixel[0] - self.cx) / self.fx, (pixel[1] - self.cy) / self.fy, 1.0])
        origin = self.position
        n = np.asarray(plane_normal, dtype=float)
        return origin + ray * ((plane_offset - n @ origin) / (n @ ray))

    def in_image(self, pixel, margin: float = 0.0) -> bool:
        u, v = pixel
        return margin - 0.5 <= u <= self.width - 0.5 - margin and margin - 0.5 <= v <= self.height - 0.5 - margin


def image_features(robot, cameras, q) -> np.ndarray:
    """Stacked pixel coordinates of the tip LED in every camera (4-D for a stereo pair)."""
    p = robot.tip(q)
    return np.concatenate([cam.project(p) for cam in cameras])


def image_jacobian(robot, cameras, q) -> np.ndarray:
    """Stacked image Jacobian L·J (4×6 for powercube7 and a stereo pair)."""
    p = robot.tip(q)
    if isinstance(robot, Vertical2):
        jac = np.zeros((3, 2))
        jac[[0, 2], :] = robot.jacobian(q)
    else:
        jac = robot.jacobian(q)
    return np.vstack([cam.project_jacobian(p) @ jac for cam in cameras])
