"""The pybullet world: the robot from sim_arm.urdf, the (virtual) target, physics.

Settings that make pybullet's multibody match the config dynamics exactly
(see sim_arm/tests/test_physics.py):
* URDF_USE_INERTIA_FROM_FILE: otherwise Bullet recomputes the inertia from
  collision shapes (and the models have none).
* linearDamping = angularDamping = 0: pybullet's defaults (0.04) add
  velocity damping that no real arm has.
* viscous friction is the URDF joint `damping` (pybullet's jointDamping,
  a torque -b·q̇ applied inside the multibody step).
* TORQUE_CONTROL needs the default velocity motors disabled (force 0).
"""
from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from rigcommon.kinematics import PowerCube7

from .urdf import LINK_RGBA, robot_model

VELOCITY, TORQUE = "velocity", "torque"


def _load_urdf_text(client: BulletClient, text: str, **kwargs) -> int:
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(text)
        path = f.name
    try:
        return client.loadURDF(path, **kwargs)
    finally:
        os.unlink(path)


class World:
    """One pybullet client holding the robot; the target LED's position (if the rig has one)."""

    def __init__(self, rig, time_step: float = 1e-3, gui: bool = False,
                 velocity_motor_torque: list[float] | None = None, gravity: bool = True,
                 initial_q=None):
        self.rig = rig
        self.client = BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        c = self.client
        c.configureDebugVisualizer(c.COV_ENABLE_GUI, 0) if gui else None
        self.time_step = time_step
        c.setTimeStep(time_step)
        self.gravity = getattr(rig.robot, "gravity", 9.81) if gravity else 0.0
        c.setGravity(0, 0, -self.gravity)
        self.model = robot_model(rig)
        self.robot = _load_urdf_text(c, self.model.urdf, useFixedBase=True,
                                     flags=c.URDF_USE_INERTIA_FROM_FILE)
        self.joints = list(self.model.joint_indices)
        self.n = len(self.joints)
        for link in [-1] + list(range(c.getNumJoints(self.robot))):
            c.changeDynamics(self.robot, link, linearDamping=0.0, angularDamping=0.0)
        for j, joint in zip(self.joints, rig.joints):
            c.changeDynamics(self.robot, j, jointDamping=joint.viscous_friction)
        # Torque available to the velocity motor of each joint, N·m.
        self.motor_torque = np.array(velocity_motor_torque if velocity_motor_torque is not None
                                     else [j.torque_constant * j.max_current for j in rig.joints], float)
        self._led_rgba = None
        self.led_hidden = False
        # The target is virtual: no body, its light is added to the images
        # (sim_arm.cameras), so it never hides nor is hidden by the arm or its LED.
        self.has_target = isinstance(rig.robot, PowerCube7)
        self.target_position = np.full(3, np.nan)
        self.sim_time = 0.0
        if initial_q is None:
            initial_q = getattr(rig.robot, "home", np.zeros(self.n))[: self.n]
        self.set_joint_positions(initial_q)

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pybullet.error:
            pass

    # --- state ---------------------------------------------------------------
    def set_joint_positions(self, q, qd=None) -> None:
        qd = np.zeros(self.n) if qd is None else qd
        for j, qi, vi in zip(self.joints, q, qd):
            self.client.resetJointState(self.robot, j, float(qi), float(vi))

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        states = self.client.getJointStates(self.robot, self.joints)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]))

    def led_position(self) -> np.ndarray:
        """World position of the LED link frame (forward kinematics of the model)."""
        state = self.client.getLinkState(self.robot, self.model.led_link, computeForwardKinematics=True)
        return np.array(state[4])

    def link_frame(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, 3×3 rotation) of a link frame in the world."""
        state = self.client.getLinkState(self.robot, link, computeForwardKinematics=True)
        rot = np.array(self.client.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), rot

    # --- actuation -----------------------------------------------------------
    def command(self, modes, values, forces=None) -> None:
        """Per joint: VELOCITY (rad/s, motor torque limited to `forces` or
        motor_torque, N·m) or TORQUE (N·m)."""
        c = self.client
        forces = self.motor_torque if forces is None else forces
        vel = [i for i, m in enumerate(modes) if m == VELOCITY]
        if vel:
            c.setJointMotorControlArray(self.robot, [self.joints[i] for i in vel], c.VELOCITY_CONTROL,
                                        targetVelocities=[float(values[i]) for i in vel],
                                        forces=[float(forces[i]) for i in vel])
        tq = [i for i, m in enumerate(modes) if m == TORQUE]
        if tq:
            joints = [self.joints[i] for i in tq]
            # Disabling the velocity motor each step is what makes TORQUE_CONTROL act.
            c.setJointMotorControlArray(self.robot, joints, c.VELOCITY_CONTROL, forces=[0.0] * len(tq))
            c.setJointMotorControlArray(self.robot, joints, c.TORQUE_CONTROL,
                                        forces=[float(values[i]) for i in tq])

    def joint_state_and_torque(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and the torques the velocity motors applied in the last step."""
        states = self.client.getJointStates(self.robot, self.joints)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]),
                np.array([s[3] for s in states]))

    def step(self) -> None:
        self.client.stepSimulation()
        self.sim_time += self.time_step

    # --- scene ---------------------------------------------------------------
    def set_target(self, xyz) -> None:
        if not self.has_target:
            return
        self.target_position = np.asarray(xyz, dtype=float)

    def set_led_hidden(self, hidden: bool) -> None:
        """Fault injection: the LED goes dark (drawn in the link colour)."""
        if hidden == self.led_hidden:
            return
        c = self.client
        if self._led_rgba is None:
            for shape in c.getVisualShapeData(self.robot):
                if shape[1] == self.model.led_link:
                    self._led_rgba = list(shape[7])
        c.changeVisualShape(self.robot, self.model.led_link,
                            rgbaColor=list(LINK_RGBA) if hidden else self._led_rgba)
        self.led_hidden = hidden


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _transform(pos, quat) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _quat_matrix(quat)
    t[:3, 3] = pos
    return t


def _axis_rotation(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
    return t


def link_frames_from_model(client, body: int, q_by_joint: dict[int, float]) -> list[np.ndarray]:
    """World transforms of every link frame, composed in double precision from
    the joint frames pybullet holds for the loaded URDF (getJointInfo parent
    frames and axes, getDynamicsInfo inertial frames). getLinkState reports
    float32-rounded values (~1e-7 m), too coarse for a 1e-9 m check."""
    base_pos, base_orn = client.getBasePositionAndOrientation(body)
    info = client.getDynamicsInfo(body, -1)
    # Base: pybullet reports the inertial frame; the link frame is that times inertial⁻¹.
    base = _transform(base_pos, base_orn) @ np.linalg.inv(_transform(info[3], info[4]))
    frames: list[np.ndarray] = []
    for j in range(client.getNumJoints(body)):
        ji = client.getJointInfo(body, j)
        parent = ji[16]
        parent_link = base if parent < 0 else frames[parent]
        parent_inertial = client.getDynamicsInfo(body, parent)
        # getJointInfo reports parentFrameOrn inverted (a URDF rpy of +90 deg
        # about x comes back as -90 deg); the position is in the parent's
        # inertial frame. Checked against getLinkState in test_urdf.py.
        x, y, z, w = ji[15]
        t = (parent_link @ _transform(parent_inertial[3], parent_inertial[4])
             @ _transform(ji[14], (-x, -y, -z, w)))
        if ji[2] == pybullet.JOINT_REVOLUTE:
            t = t @ _axis_rotation(ji[13], q_by_joint.get(j, 0.0))
        frames.append(t)
    return frames
