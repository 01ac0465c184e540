"""URDF models generated from the rig config (no hand-copied numbers).

PowerCube7: the standard-DH chain of rigcommon.kinematics.PowerCube7. Each
revolute joint i rotates about the z axis of DH frame i-1, so URDF link i is
DH frame i-1 rotated by theta_i; the constant part of the DH step,
Tz(d_i)·Rx(alpha_i), becomes the origin of joint i+1 (a_i = 0). The LED is
a fixed link at Tz(d7)·led_offset, i.e. exactly PowerCube7.tip.

Vertical2: two links in the world x–z plane, joint axes along -y so that a
positive angle turns +x towards +z (the config's convention); the LED is a
fixed link at (l2, 0, 0) of link 2. Link visuals sit behind the arm plane (as
seen from the camera at +y) so that they never cover the LED.

Link indices in pybullet: joints 0..n-1 are the revolute joints (their child
link has the same index); index n is the LED link.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from rigcommon.kinematics import POWERCUBE7_ALPHA, PowerCube7, Vertical2

LINK_RGBA = (0.55, 0.57, 0.6, 1.0)
MODULE_RGBA = (0.3, 0.32, 0.36, 1.0)


@dataclass(frozen=True)
class Model:
    """A generated URDF and the indices the simulator needs."""
    urdf: str
    joint_indices: tuple[int, ...]
    led_link: int


def _f(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _rgba(color) -> tuple[float, float, float, float]:
    """Config colour [r, g, b] in 0..255 to URDF rgba."""
    r, g, b = (float(c) / 255.0 for c in color[:3])
    return (r, g, b, 1.0)


def _inertial(mass: float, com, ixx: float, iyy: float, izz: float) -> str:
    return (f'<inertial><origin xyz="{_vec(com)}" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
            f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>'
            f'</inertial>')


def _visual(geometry: str, xyz, rgba, rpy=(0, 0, 0)) -> str:
    return (f'<visual><origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/><geometry>{geometry}</geometry>'
            f'<material name="{_material_name(rgba)}"><color rgba="{_vec(rgba)}"/></material></visual>')


def _material_name(rgba) -> str:
    # URDF materials are global by name: one name per colour.
    return "rgba_" + "_".join(f"{int(round(c * 1000))}" for c in rgba)


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Solid cylinder along z, about its centre."""
    side = mass * (3 * radius ** 2 + length ** 2) / 12.0
    return side, side, mass * radius ** 2 / 2.0


def _led_link(name: str, radius: float, rgba) -> str:
    # Massless fixed links are merged into their parent's inertia by Bullet;
    # give it a negligible mass so the dynamics are those of the config.
    sphere = f'<sphere radius="{_f(radius)}"/>'
    return (f'<link name="{name}">{_inertial(1e-6, (0, 0, 0), 1e-12, 1e-12, 1e-12)}'
            f'{_visual(sphere, (0, 0, 0), rgba)}</link>')


def powercube7_urdf(robot: PowerCube7, led_rgba, module_size: float = 0.09,
                    link_radius: float = 0.035) -> Model:
    d = robot.dh_d
    base = _visual('<box size="0.16 0.16 0.02"/>', (0, 0, -0.01), MODULE_RGBA)
    parts = ['<?xml version="1.0"?>', '<robot name="powercube7">',
             f'<link name="base">{_inertial(1.0, (0, 0, 0), 0.01, 0.01, 0.01)}{base}</link>']
    for i, joint in enumerate(robot.joints):
        length = d[i]
        mass = joint.mass if joint.mass > 0 else 1.0
        visuals = [_visual(f'<box size="{_vec([module_size] * 3)}"/>', (0, 0, 0), MODULE_RGBA)]
        if i == 6:
            # A thin tool stick ending 2.5 LED radii short of the LED centre
            # (the LED sits on a clear mount), so the arm hides the LED only
            # when a camera looks along the tool from behind (within ~30 deg).
            stick_r, stick_len = 0.5 * robot.led_radius, length - 2.5 * robot.led_radius
            visuals = [_visual(f'<cylinder radius="{_f(stick_r)}" length="{_f(stick_len)}"/>',
                               (0, 0, stick_len / 2), LINK_RGBA)]
            com, (ixx, iyy, izz) = (0, 0, length / 2), _cylinder_inertia(mass, stick_r, length)
        elif length > 0:
            visuals.append(_visual(f'<cylinder radius="{_f(link_radius)}" length="{_f(length)}"/>',
                                   (0, 0, length / 2), LINK_RGBA))
            com, (ixx, iyy, izz) = (0, 0, length / 2), _cylinder_inertia(mass, link_radius, length)
        else:
            com = (0, 0, 0)
            ixx = iyy = izz = mass * module_size ** 2 / 6.0   # solid cube
        parts.append(f'<link name="link{i + 1}">{_inertial(mass, com, ixx, iyy, izz)}{"".join(visuals)}</link>')
        if i == 0:
            origin = '<origin xyz="0 0 0" rpy="0 0 0"/>'
        else:
            origin = f'<origin xyz="0 0 {_f(d[i - 1])}" rpy="{_f(POWERCUBE7_ALPHA[i - 1])} 0 0"/>'
        parent = "base" if i == 0 else f"link{i}"
        parts.append(
            f'<joint name="{joint.name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i + 1}"/>{origin}<axis xyz="0 0 1"/>'
            f'<limit lower="{_f(joint.min)}" upper="{_f(joint.max)}" effort="1000" '
            f'velocity="{_f(joint.max_velocity)}"/><dynamics damping="0" friction="0"/></joint>')
    parts.append(_led_link("led", robot.led_radius, led_rgba))
    led_xyz = (robot.led_offset[0], robot.led_offset[1], d[6] + robot.led_offset[2])
    # POWERCUBE7_ALPHA[6] is 0: frame 7 = link7 frame translated by d7.
    assert POWERCUBE7_ALPHA[6] == 0.0
    parts.append(f'<joint name="led_mount" type="fixed"><parent link="link7"/><child link="led"/>'
                 f'<origin xyz="{_vec(led_xyz)}" rpy="0 0 0"/></joint>')
    parts.append("</robot>")
    return Model(urdf="\n".join(parts), joint_indices=tuple(range(7)), led_link=7)


def vertical2_urdf(robot: Vertical2, led_rgba, link_width: float = 0.02,
                   visual_depth: float = 0.03) -> Model:
    """The arm plane is y = 0; visuals are drawn at y = -visual_depth."""
    lengths = (robot.l1, robot.l2)
    base = _visual('<cylinder radius="0.02" length="0.02"/>', (0, -visual_depth - 0.02, 0),
                   MODULE_RGBA, rpy=(math.pi / 2, 0, 0))
    parts = ['<?xml version="1.0"?>', '<robot name="vertical2">',
             f'<link name="base">{_inertial(1.0, (0, 0, 0), 0.01, 0.01, 0.01)}{base}</link>']
    for i, joint in enumerate(robot.joints):
        length, mass, com, inertia = lengths[i], robot.masses[i], robot.coms[i], robot.inertias[i]
        # Visual bar stops short of the next joint / the LED.
        bar = length - (2.5 * robot.led_radius if i == 1 else 0.0)
        visual = _visual(f'<box size="{_f(bar)} {_f(link_width)} {_f(link_width)}"/>',
                         (bar / 2, -visual_depth - i * link_width, 0), LINK_RGBA)
        # Planar link: only the inertia about the joint axis (y) matters; the
        # others are those of a thin bar so the tensor stays physical.
        small = mass * link_width ** 2 / 6.0
        parts.append(f'<link name="link{i + 1}">{_inertial(mass, (com, 0, 0), small, inertia, inertia + small)}'
                     f'{visual}</link>')
        parent = "base" if i == 0 else f"link{i}"
        origin = "0 0 0" if i == 0 else f"{_f(lengths[0])} 0 0"
        parts.append(
            f'<joint name="{joint.name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i + 1}"/><origin xyz="{origin}" rpy="0 0 0"/><axis xyz="0 -1 0"/>'
            f'<limit lower="{_f(joint.min)}" upper="{_f(joint.max)}" effort="1000" '
            f'velocity="{_f(joint.max_velocity)}"/>'
            f'<dynamics damping="{_f(joint.viscous_friction)}" friction="0"/></joint>')
    parts.append(_led_link("led", robot.led_radius, led_rgba))
    parts.append(f'<joint name="led_mount" type="fixed"><parent link="link2"/><child link="led"/>'
                 f'<origin xyz="{_f(robot.l2)} 0 0" rpy="0 0 0"/></joint>')
    parts.append("</robot>")
    return Model(urdf="\n".join(parts), joint_indices=(0, 1), led_link=2)


def sphere_urdf(radius: float, rgba) -> str:
    """A static, collision-free sphere (an LED alone, for rendering checks)."""
    return ('<?xml version="1.0"?><robot name="sphere">'
            + _led_link("sphere", radius, rgba).replace("1e-06", "0.0") + "</robot>")


def robot_model(rig) -> Model:
    """The URDF of a loaded rig (rigcommon.config.Rig)."""
    led_rgba = _rgba(rig.leds.get("end_effector", {}).get("color", [200, 0, 0]))
    if isinstance(rig.robot, PowerCube7):
        return powercube7_urdf(rig.robot, led_rgba)
    if isinstance(rig.robot, Vertical2):
        return vertical2_urdf(rig.robot, led_rgba)
    raise TypeError(f"no URDF for robot {type(rig.robot).__name__}")
