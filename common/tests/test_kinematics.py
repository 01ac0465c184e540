import json
import subprocess

import numpy as np
import pytest

from rigcommon.config import REPO_ROOT, load_rig, parse_camera
from rigcommon.kinematics import image_features, image_jacobian

VECTORS = json.loads((REPO_ROOT / "tests" / "vectors" / "kinematics.json").read_text())
TOL = 1e-9


@pytest.fixture(scope="module")
def pc():
    return load_rig("powercube7")


@pytest.fixture(scope="module")
def v2():
    return load_rig("vertical2")


def test_vectors_match_current_config(pc, v2):
    assert VECTORS["config_hash"] == {"powercube7": pc.hash, "vertical2": v2.hash}, \
        "config changed: re-run tools/gen_kinematics_vectors.py"


def test_powercube7_matches_shared_vectors(pc):
    for case in VECTORS["powercube7"]:
        q = case["q"]
        assert np.linalg.norm(pc.robot.tip(q) - case["tip"]) < TOL
        assert np.abs(pc.robot.jacobian(q) - case["jacobian"]).max() < TOL
        for cam, expect in zip(pc.cameras, case["cameras"]):
            assert np.linalg.norm(cam.project(case["tip"]) - expect["pixel"]) < TOL
            assert np.abs(cam.project_jacobian(case["tip"]) - expect["project_jacobian"]).max() < TOL
        assert np.abs(image_jacobian(pc.robot, pc.cameras, q) - case["image_jacobian"]).max() < 1e-6


def test_vertical2_matches_shared_vectors(v2):
    for case in VECTORS["vertical2"]:
        q = case["q"]
        assert np.linalg.norm(v2.robot.tip_plane(q) - case["tip_plane"]) < TOL
        assert np.abs(v2.robot.jacobian(q) - case["jacobian"]).max() < TOL
        assert np.abs(v2.robot.jacobian_with_lengths(q, 0.105, 0.105) - case["jacobian_estimated"]).max() < TOL
        assert np.linalg.norm(v2.robot.gravity_torque(q) - case["gravity_torque"]) < TOL
        assert np.linalg.norm(v2.cameras[0].project(v2.robot.tip(q)) - case["pixel"]) < TOL


def test_distorted_camera_matches_shared_vectors():
    cam = parse_camera(VECTORS["distorted_camera"]["config"], "test")
    for case in VECTORS["distorted_camera"]["cases"]:
        assert np.linalg.norm(cam.project(case["point"]) - case["pixel"]) < TOL
        assert np.abs(cam.project_jacobian(case["point"]) - case["project_jacobian"]).max() < 1e-6


def central_difference(f, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = h
        cols.append((np.asarray(f(x + d)) - np.asarray(f(x - d))) / (2 * h))
    return np.stack(cols, axis=-1)


def test_analytic_jacobians_match_finite_differences(pc, v2):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = np.array([rng.uniform(j.min, j.max) for j in pc.joints])
        num = central_difference(lambda x: pc.robot.tip(np.concatenate([x, q[6:]])), q[:6])
        assert np.abs(pc.robot.jacobian(q) - num).max() < 1e-7
        num = central_difference(lambda x: image_features(pc.robot, pc.cameras, np.concatenate([x, q[6:]])), q[:6])
        lj = image_jacobian(pc.robot, pc.cameras, q)
        assert np.abs(lj - num).max() < 1e-4 * (1 + np.abs(num).max())
        q2 = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3)])
        assert np.abs(v2.robot.jacobian(q2) - central_difference(v2.robot.tip_plane, q2)).max() < 1e-7
    cam = parse_camera(VECTORS["distorted_camera"]["config"], "test")
    for case in VECTORS["distorted_camera"]["cases"]:
        num = central_difference(cam.project, case["point"])
        assert np.abs(cam.project_jacobian(case["point"]) - num).max() < 1e-4 * (1 + np.abs(num).max())


def test_gravity_torque_is_the_gradient_of_potential_energy(v2):
    r = v2.robot
    (m1, m2), (lc1, lc2), g = r.masses, r.coms, r.gravity

    def potential(q):
        z1 = lc1 * np.sin(q[0])
        z2 = r.l1 * np.sin(q[0]) + lc2 * np.sin(q[0] + q[1])
        return g * (m1 * z1 + m2 * z2)

    for q in ([0.3, -0.4], [1.2, 0.9], [-2.0, 2.5]):
        assert np.abs(r.gravity_torque(q) - central_difference(potential, q)).max() < 1e-6


def test_rig_fk_matches_equation_1_at_random_configurations(pc, vectors_tool):
    rng = np.random.default_rng(7)
    r = pc.robot
    for _ in range(10):
        q = [float(rng.uniform(j.min, j.max)) for j in pc.joints]
        out = subprocess.run([str(REPO_ROOT / ".venv" / "bin" / "rig"), "fk", "--robot", "powercube7",
                              "--q", *map(repr, q)], capture_output=True, text=True, check=True)
        got = json.loads(out.stdout)["position"]
        assert np.linalg.norm(np.array(got) - vectors_tool.eq1_tip(q, r.d1, r.d3, r.d5, r.d7)) < 1e-9


def test_rig_fk_vertical2_and_project():
    rig = str(REPO_ROOT / ".venv" / "bin" / "rig")
    out = subprocess.run([rig, "fk", "--robot", "vertical2", "--q", "0", "0"], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout)["position"] == pytest.approx([0.42, 0.0, 0.0], abs=1e-12)
    out = subprocess.run([rig, "project", "--camera", "left", "--point", "0", "0.55", "0.115"],
                         capture_output=True, text=True, check=True)
    # The left camera looks at the workspace centre: it projects to the principal point.
    assert json.loads(out.stdout)["pixel"] == pytest.approx([159.5, 119.5], abs=1e-9)
    bad = subprocess.run([rig, "fk", "--robot", "vertical2", "--q", "0"], capture_output=True, text=True)
    assert bad.returncode == 2 and "has 2 joints" in bad.stderr


def test_both_cameras_see_the_whole_workspace_with_margin(pc):
    ws = pc.workspace
    grid = np.stack(np.meshgrid(*[np.linspace(*ws[a], 7) for a in "xyz"]), -1).reshape(-1, 3)
    for cam in pc.cameras:
        pixels = np.array([cam.project(p) for p in grid])
        assert all(cam.in_image(px, margin=10) for px in pixels), cam.name
        # About 3 mm per pixel across the workspace (DESIGN §4.1; see config comment).
        depth = np.array([cam.to_camera(p)[2] for p in grid])
        assert 2.5e-3 < depth.min() / cam.fx and depth.max() / cam.fx < 4.5e-3


def test_vertical2_start_pose_gravity_dominates_pd_torque(v2):
    """DESIGN §4.2: gravity at the start pose is a few times the PD torque of a
    15 px error, so that PD alone leaves a visible steady-state error."""
    r, cam = v2.robot, v2.cameras[0]
    start = v2.tasks["square-x"]["start_px"]
    x, z = start[0] / cam.fx, start[1] / cam.fy   # R = I, 1 px = 1/fx m in the plane
    q = r.inverse(x, z)
    assert np.linalg.norm(cam.project(r.tip(q)) - (np.array(v2.image_frame["origin_px"]) + start)) < 1e-9
    j_est = r.jacobian_with_lengths(q, 0.105, 0.105)
    pd = max(np.abs(j_est.T @ (0.2 * np.array(e))).max() for e in ([15, 0], [0, 15]))
    ratio = np.abs(r.gravity_torque(q)).max() / pd
    assert 2 <= ratio <= 6
