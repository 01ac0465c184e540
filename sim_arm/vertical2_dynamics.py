"""Lagrangian model of the 2-DOF vertical rig, straight from the config.

M(q) q̈ + C(q, q̇) + G(q) + B q̇ = τ with relative joint angles (q1 from the
world +x axis towards +z, q2 relative to link 1), point-mass-plus-inertia
links (mass m_i, centre of mass at lc_i along the link, inertia I_i about
it), viscous friction B = diag(b_i). The pybullet model must agree with it;
sim_arm/tests/test_physics.py checks that.
"""
from __future__ import annotations

import math

import numpy as np

from rigcommon.kinematics import Vertical2


def mass_matrix(robot: Vertical2, q) -> np.ndarray:
    (m1, m2), (lc1, lc2), (i1, i2), l1 = robot.masses, robot.coms, robot.inertias, robot.l1
    c2 = math.cos(q[1])
    m11 = m1 * lc1 ** 2 + i1 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * c2) + i2
    m12 = m2 * (lc2 ** 2 + l1 * lc2 * c2) + i2
    m22 = m2 * lc2 ** 2 + i2
    return np.array([[m11, m12], [m12, m22]])


def coriolis(robot: Vertical2, q, qd) -> np.ndarray:
    h = robot.masses[1] * robot.l1 * robot.coms[1] * math.sin(q[1])
    return np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])


def friction(robot: Vertical2) -> np.ndarray:
    return np.array([j.viscous_friction for j in robot.joints])


def acceleration(robot: Vertical2, q, qd, torque) -> np.ndarray:
    rhs = (np.asarray(torque, dtype=float) - coriolis(robot, q, qd)
           - robot.gravity_torque(q) - friction(robot) * np.asarray(qd, dtype=float))
    return np.linalg.solve(mass_matrix(robot, q), rhs)


def simulate(robot: Vertical2, q0, qd0, duration: float, dt: float = 1e-4,
             torque=(0.0, 0.0), sample_every: float | None = None):
    """RK4 integration; returns (times, q, qd) sampled every `sample_every` s."""
    state = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])

    def deriv(s):
        return np.concatenate([s[2:], acceleration(robot, s[:2], s[2:], torque)])

    steps = int(round(duration / dt))
    every = max(1, int(round((sample_every or dt) / dt)))
    times, qs, qds = [0.0], [state[:2].copy()], [state[2:].copy()]
    for k in range(1, steps + 1):
        k1 = deriv(state)
        k2 = deriv(state + dt / 2 * k1)
        k3 = deriv(state + dt / 2 * k2)
        k4 = deriv(state + dt * k3)
        state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k % every == 0:
            times.append(k * dt)
            qs.append(state[:2].copy())
            qds.append(state[2:].copy())
    return np.array(times), np.array(qs), np.array(qds)
