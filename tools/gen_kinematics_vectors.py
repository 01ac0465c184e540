#!/usr/bin/env python3
"""Writes tests/vectors/kinematics.json: the shared test vectors that the C++
(GoogleTest) and Python (pytest) kinematics must both reproduce to 1e-9.

Tips of powercube7 come from a direct transcription of seed 1 Eq. (1) (with
the y-equation typo fixed), not from the DH chain the libraries use; the rest
from rigcommon.kinematics, which the tests also check against finite
differences. Re-run after changing config/rigs/*.yaml:
    .venv/bin/python tools/gen_kinematics_vectors.py
"""
import json
import math
from pathlib import Path

import numpy as np

from rigcommon.config import REPO_ROOT, load_rig, parse_camera
from rigcommon.kinematics import image_jacobian

OUT = REPO_ROOT / "tests" / "vectors" / "kinematics.json"
N = 25

# A camera with every distortion term and rvec/tvec extrinsics, so that the
# distortion path and Rodrigues are covered too.
DISTORTED_CAMERA = {
    "name": "distorted", "width": 640, "height": 480, "fx": 520.0, "fy": 515.0, "cx": 322.0, "cy": 238.5,
    "distortion": [-0.21, 0.08, 0.0012, -0.0007, -0.015],
    "extrinsics": {"rvec": [0.31, -0.52, 0.17], "tvec": [0.05, -0.12, 1.9]},
}


def eq1_tip(q, d1, d3, d5, d7):
    c = [math.cos(a) for a in q[:6]]
    s = [math.sin(a) for a in q[:6]]
    c1, c2, c3, c4, c5, c6 = c
    s1, s2, s3, s4, s5, s6 = s
    x = ((-(((c1*c2*c3 - s1*s3)*c4 - c1*s2*s4)*c5 + (-c1*c2*s3 - s1*c3)*s5)*s6
          + (-(c1*c2*c3 - s1*s3)*s4 - c1*s2*c4)*c6)*d7
         + (-(c1*c2*c3 - s1*s3)*s4 - c1*s2*c4)*d5 - c1*s2*d3)
    y = ((-(((s1*c2*c3 + c1*s3)*c4 - s1*s2*s4)*c5 + (-s1*c2*s3 + c1*c3)*s5)*s6
          + (-(s1*c2*c3 + c1*s3)*s4 - s1*s2*c4)*c6)*d7
         + (-(s1*c2*c3 + c1*s3)*s4 - s1*s2*c4)*d5 - s1*s2*d3)
    z = ((-((s2*c3*c4 + c2*s4)*c5 - s2*s3*s5)*s6 + (-s2*c3*s4 + c2*c4)*c6)*d7
         + (-s2*c3*s4 + c2*c4)*d5 + c2*d3 + d1)
    return [x, y, z]


def random_joints(rng, joints):
    return [float(rng.uniform(j.min, j.max)) for j in joints]


def main():
    rng = np.random.default_rng(20101)
    pc = load_rig("powercube7")
    robot = pc.robot
    if np.any(robot.led_offset != 0):
        raise SystemExit("Eq. (1) gives the flange point; set led_offset to 0 to generate vectors")
    powercube = []
    for _ in range(N):
        q = random_joints(rng, robot.joints)
        tip = eq1_tip(q, robot.d1, robot.d3, robot.d5, robot.d7)
        cams = [{"pixel": cam.project(tip).tolist(),
                 "project_jacobian": cam.project_jacobian(tip).tolist()} for cam in pc.cameras]
        powercube.append({"q": q, "tip": tip, "jacobian": robot.jacobian(q).tolist(),
                          "cameras": cams, "image_jacobian": image_jacobian(robot, pc.cameras, q).tolist()})

    v2 = load_rig("vertical2")
    vertical = []
    for _ in range(N):
        q = random_joints(rng, v2.robot.joints)
        tip = v2.robot.tip(q)
        vertical.append({"q": q, "tip_plane": v2.robot.tip_plane(q).tolist(),
                         "jacobian": v2.robot.jacobian(q).tolist(),
                         "jacobian_estimated": v2.robot.jacobian_with_lengths(q, 0.105, 0.105).tolist(),
                         "gravity_torque": v2.robot.gravity_torque(q).tolist(),
                         "pixel": v2.cameras[0].project(tip).tolist()})

    cam = parse_camera(DISTORTED_CAMERA, "distorted test camera")
    distorted = []
    for _ in range(N):
        p = (cam.position + cam.rotation.T @ np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.45, 0.45),
                                                        rng.uniform(1.2, 2.6)])).tolist()
        distorted.append({"point": p, "pixel": cam.project(p).tolist(),
                          "project_jacobian": cam.project_jacobian(p).tolist()})

    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({
        "generated_by": "tools/gen_kinematics_vectors.py",
        "config_hash": {"powercube7": pc.hash, "vertical2": v2.hash},
        "powercube7": powercube, "vertical2": vertical,
        "distorted_camera": {"config": DISTORTED_CAMERA, "cases": distorted},
    }, indent=1))
    print(f"wrote {OUT.relative_to(REPO_ROOT)}")


if __name__ == "__main__":
    main()
