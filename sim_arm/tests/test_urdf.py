"""The generated URDFs, as pybullet loads them, are the config kinematics."""
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from rigcommon.config import REPO_ROOT
from sim_arm.tests.sampling import random_joints
from sim_arm.urdf import robot_model
from sim_arm.world import World, link_frames_from_model

VECTORS = json.loads((REPO_ROOT / "tests" / "vectors" / "kinematics.json").read_text())


@pytest.fixture(params=["powercube7", "vertical2"])
def rig_world(request, powercube7, vertical2):
    rig = {"powercube7": powercube7, "vertical2": vertical2}[request.param]
    world = World(rig)
    yield rig, world
    world.close()


def test_urdf_is_well_formed_and_uses_config(powercube7, vertical2):
    root = ET.fromstring(robot_model(powercube7).urdf)
    masses = [float(link.find("inertial/mass").get("value")) for link in root.findall("link")
              if link.get("name").startswith("link")]
    assert masses == [j.mass for j in powercube7.joints]
    limits = [float(j.find("limit").get("upper")) for j in root.findall("joint") if j.get("type") == "revolute"]
    assert limits == pytest.approx([j.max for j in powercube7.joints])
    root = ET.fromstring(robot_model(vertical2).urdf)
    damping = [float(j.find("dynamics").get("damping")) for j in root.findall("joint")
               if j.get("type") == "revolute"]
    assert damping == [j.viscous_friction for j in vertical2.joints]
    inertia = [float(link.find("inertial/inertia").get("iyy")) for link in root.findall("link")
               if link.get("name").startswith("link")]
    assert inertia == list(vertical2.robot.inertias)


def test_tip_equals_kinematics_to_1e_9(rig_world):
    rig, world = rig_world
    rng = np.random.default_rng(7)
    configs = [np.asarray(v["q"]) for v in VECTORS[rig.name]] + [random_joints(rig, rng) for _ in range(200)]
    worst = 0.0
    for q in configs:
        frames = link_frames_from_model(world.client, world.robot, dict(zip(world.joints, q)))
        worst = max(worst, np.abs(frames[world.model.led_link][:3, 3] - rig.robot.tip(q)).max())
    assert worst < 1e-9


def test_joint_frames_are_what_pybullet_simulates(rig_world):
    """The double-precision composition equals pybullet's own (float32) link states."""
    rig, world = rig_world
    rng = np.random.default_rng(8)
    for _ in range(30):
        q = random_joints(rig, rng)
        world.set_joint_positions(q)
        frames = link_frames_from_model(world.client, world.robot, dict(zip(world.joints, q)))
        for link in range(len(frames)):
            pos, rot = world.link_frame(link)
            assert np.abs(frames[link][:3, 3] - pos).max() < 1e-6
            assert np.abs(frames[link][:3, :3] - rot).max() < 1e-6
        assert np.abs(world.led_position() - rig.robot.tip(q)).max() < 1e-6


def test_powercube7_dh_frames(powercube7):
    """Each revolute joint axis is the z axis of DH frame i-1 (PowerCube7.frames)."""
    world = World(powercube7)
    q = random_joints(powercube7, np.random.default_rng(9))
    frames = link_frames_from_model(world.client, world.robot, dict(zip(world.joints, q)))
    dh = powercube7.robot.frames(q)
    for i in range(7):
        assert np.allclose(frames[i][:3, 2], dh[i][:3, 2], atol=1e-12)
        assert np.allclose(frames[i][:3, 3], dh[i][:3, 3], atol=1e-12)
    world.close()
