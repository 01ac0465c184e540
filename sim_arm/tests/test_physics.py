"""Physics: the 2-DOF rig obeys the config's Lagrangian dynamics; module
drives reach the joints (velocity limits, torque = k_t·I, brake)."""
import dataclasses

import numpy as np
import pytest

from powercube import codec as c
from sim_arm import vertical2_dynamics as dyn
from sim_arm.simulator import SimSettings, Simulator
from sim_arm.world import TORQUE, World


def fall(rig, q0, duration, dt):
    world = World(rig, time_step=dt, initial_q=q0)
    traj = []
    for _ in range(int(round(duration / dt))):
        world.command([TORQUE, TORQUE], [0.0, 0.0])
        world.step()
        traj.append(world.joint_state()[0])
    world.close()
    return np.array(traj)


def reference(rig, q0, duration, dt):
    _, qs, _ = dyn.simulate(rig.robot, q0, [0, 0], duration, dt=1e-4, sample_every=dt)
    return qs[1:]


def test_zero_torque_fall_matches_lagrangian_model(vertical2):
    q0, duration = np.array([0.3, -0.5]), 0.6
    err_1ms = np.abs(fall(vertical2, q0, duration, 1e-3) - reference(vertical2, q0, duration, 1e-3)).max()
    err_02ms = np.abs(fall(vertical2, q0, duration, 2e-4) - reference(vertical2, q0, duration, 2e-4)).max()
    # The arm swings through more than a radian ...
    assert np.abs(reference(vertical2, q0, duration, 1e-3) - q0).max() > 1.0
    # ... and pybullet follows the model up to its first-order integration error,
    # which shrinks with the step.
    assert err_1ms < 0.01
    assert err_02ms < 0.3 * err_1ms


def test_viscous_friction_is_the_configs(vertical2):
    """With 10x the friction the fall differs; the model with that friction still matches."""
    joints = [dataclasses.replace(j, viscous_friction=10 * j.viscous_friction) for j in vertical2.joints]
    heavy = dataclasses.replace(vertical2, robot=dataclasses.replace(vertical2.robot, joints=joints))
    q0, duration = np.array([0.3, -0.5]), 0.6
    sim = fall(heavy, q0, duration, 1e-3)
    assert np.abs(sim - reference(heavy, q0, duration, 1e-3)).max() < 0.01
    assert np.abs(sim - reference(vertical2, q0, duration, 1e-3)).max() > 0.05


def start_modules(sim, now=0.0):
    for m in sim.modules:
        m.handle(c.reset(m.module_id).to_message(), now)
        m.handle(c.home(m.module_id).to_message(), now)
    sim.step(int(0.1 / sim.settings.time_step))   # homing takes homing_time


def settings(**kw):
    return dataclasses.replace(SimSettings(), **kw)


def test_current_mode_torque_is_kt_times_current(vertical2):
    """FCUR with I = G(q)/k_t holds the arm still against gravity; with 1.2 I it rises."""
    sim = Simulator(vertical2, settings(gravity=True, hold_torque=20.0))
    start_modules(sim)
    q0 = sim.q.copy()
    current = vertical2.robot.gravity_torque(q0) / np.array([j.torque_constant for j in vertical2.joints])
    for m, i in zip(sim.modules, current):
        m.handle(c.set_motion(m.module_id, c.FCUR, float(i)).to_message(), sim.sim_time)
    sim.step(300)
    # float32 currents on the wire: the residual torque is ~1e-7 N·m
    assert np.abs(sim.q - q0).max() < 2e-3
    for m, i in zip(sim.modules, current):
        m.handle(c.set_motion(m.module_id, c.FCUR, float(1.2 * i)).to_message(), sim.sim_time)
    sim.step(300)
    assert sim.q[0] > q0[0] + 0.05
    sim.close()


def test_velocity_commands_follow_module_limits(powercube7):
    sim = Simulator(powercube7, settings(gravity=False, velocity_motor_torque=300.0, hold_torque=300.0))
    start_modules(sim)
    q0 = sim.q.copy()
    wanted = np.array([5.0, -0.5, 0.5, -0.5, 0.5, -0.5, 1.0])   # joint 1 beyond its 2.618 rad/s
    for m, v in zip(sim.modules, wanted):
        m.handle(c.set_motion(m.module_id, c.FVEL_EXT, float(v)).to_message(), sim.sim_time)
    sim.step(100)   # 0.1 s: still accelerating at MaxAcc on joint 1
    acc = powercube7.joints[0].max_acceleration
    assert sim.qd[0] == pytest.approx(acc * 0.1, rel=0.05)
    sim.step(400)
    expected = np.clip(wanted, [-j.max_velocity for j in powercube7.joints], [j.max_velocity for j in powercube7.joints])
    assert sim.qd == pytest.approx(expected, abs=1e-3)
    assert np.all(np.sign(sim.q - q0) == np.sign(wanted))
    # Halt: the brake holds the joint where it is
    for m in sim.modules:
        m.handle(c.halt(m.module_id).to_message(), sim.sim_time)
    sim.step(50)
    q_halt = sim.q.copy()
    sim.step(200)
    assert np.abs(sim.q - q_halt).max() < 1e-3
    assert np.abs(sim.qd).max() < 1e-3
    sim.close()


def test_ramp_reaches_target_position(vertical2):
    sim = Simulator(vertical2, settings(gravity=True))
    start_modules(sim)
    goal = sim.q + np.array([0.4, -0.3])
    for m, g in zip(sim.modules, goal):
        m.handle(c.set_motion(m.module_id, c.FRAMP, float(g)).to_message(), sim.sim_time)
    sim.step(1500)
    assert sim.q == pytest.approx(goal, abs=2e-3)
    sim.close()


def test_idle_modules_brake_and_halted_arm_does_not_fall(vertical2):
    """Not homed: motion refused, the brake holds the arm against gravity."""
    sim = Simulator(vertical2, settings(gravity=True))
    q0 = sim.q.copy()
    sim.modules[0].handle(c.set_motion(1, c.FCUR, 0.0).to_message(), 0.0)
    sim.step(500)
    assert np.abs(sim.q - q0).max() < 1e-3
    sim.close()
