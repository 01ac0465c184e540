"""Render a checkerboard at N poses through the rig's configured cameras with
pybullet's CPU renderer, for vision_calibrate.

Writes DIR/<camera>_NNN.png (8-bit grey) and DIR/poses.yaml: the board
(inner corners cols × rows, square size) and each pose as board → world
(x_world = R(rvec) p_board + tvec; board frame: origin at the first inner
corner, x along a row, y down the columns, z into the board). Pose 0 is the
reference that fixes the world frame for the calibrated extrinsics.

    .venv/bin/python -m sim_arm.render_calibration --rig powercube7 --out /tmp/calib
"""
from __future__ import annotations

import argparse
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pybullet as p
import yaml

from rigcommon.config import load_rig
from rigcommon.kinematics import rotation_from_rvec

from .offline_render import render_image


def write_png(path: Path, gray: np.ndarray) -> None:
    h, w = gray.shape
    raw = b"".join(b"\x00" + gray[y].tobytes() for y in range(h))
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    path.write_bytes(png)


def rvec_from_rotation(r: np.ndarray) -> np.ndarray:
    x, y, z, w = quaternion(r)
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    s = np.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.zeros(3)
    return np.array([x, y, z]) / s * 2 * np.arctan2(s, w)


def black_squares_mesh(cols: int, rows: int, square: float):
    """Vertices and (double-sided) triangles of the black squares, board frame.
    Squares (a, b), a in 0..cols, b in 0..rows, span [(a-1) s, a s] × [(b-1) s, b s];
    the empty space around is the renderer's white: the board's white."""
    verts, idx = [], []
    for b in range(rows + 1):
        for a in range(cols + 1):
            if (a + b) % 2:
                continue
            x0, y0 = (a - 1) * square, (b - 1) * square
            base = len(verts)
            verts += [[x0, y0, 0], [x0 + square, y0, 0], [x0 + square, y0 + square, 0], [x0, y0 + square, 0]]
            idx += [base, base + 1, base + 2, base, base + 2, base + 3,
                    base, base + 2, base + 1, base, base + 3, base + 2]
    return verts, idx


def random_poses(n: int, rng, cols: int, rows: int, square: float, centre, spread, cameras):
    """Board → world poses facing the cameras (+y), tilted up to ±40°, with the
    whole board (and a square of margin) inside every image."""
    # Board x = world -x (image right for cameras looking along -y), y = world -z, z = world -y.
    base = np.array([[-1.0, 0, 0], [0, 0, -1.0], [0, -1.0, 0]]).T
    mid = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0])
    outline = [np.array([x, y, 0]) for x in (-2 * square, (cols + 1) * square) for y in (-2 * square, (rows + 1) * square)]
    poses = []
    while len(poses) < n:
        k = len(poses)
        tilt = np.radians(rng.uniform([-40, -15, -40], [40, 15, 40])) if k else np.zeros(3)
        r = rotation_from_rvec(tilt) @ base
        c = np.asarray(centre) + (rng.uniform(-1, 1, 3) * spread if k else 0)
        t = c - r @ mid
        if all(cam.in_image(cam.project(r @ q + t), margin=2) for cam in cameras for q in outline):
            poses.append((r, t))
    return poses


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rig", required=True)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--poses", type=int, default=30)
    ap.add_argument("--cols", type=int, default=9, help="inner corners per row")
    ap.add_argument("--rows", type=int, default=6, help="inner corners per column")
    ap.add_argument("--square", type=float, default=0.06, help="m")
    ap.add_argument("--supersample", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)

    rig = load_rig(a.rig)
    if rig.robot.__class__.__name__ != "PowerCube7":
        print("render_calibration: the board poses are laid out for the powercube7 stereo pair", file=sys.stderr)
        return 2
    ws = rig.workspace
    centre = [(lo + hi) / 2 for lo, hi in (ws["x"], ws["y"], ws["z"])] if isinstance(ws, dict) else [0, 0.55, 0.115]
    rng = np.random.default_rng(a.seed)
    a.out.mkdir(parents=True, exist_ok=True)
    client = p.connect(p.DIRECT)
    try:
        verts, idx = black_squares_mesh(a.cols, a.rows, a.square)
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, rgbaColor=[0, 0, 0, 1],
                                  physicsClientId=client)
        board = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, physicsClientId=client)
        poses = random_poses(a.poses, rng, a.cols, a.rows, a.square, centre, np.array([0.35, 0.1, 0.22]), rig.cameras)
        records = []
        for k, (r, t) in enumerate(poses):
            quat = quaternion(r)
            p.resetBasePositionAndOrientation(board, t.tolist(), quat, physicsClientId=client)
            for cam in rig.cameras:
                rgb = render_image(client, cam, supersample=a.supersample, flat=True)
                gray = np.rint(rgb.astype(float).mean(axis=2)).astype(np.uint8)
                write_png(a.out / f"{cam.name}_{k:03d}.png", gray)
            records.append({"rvec": rvec_from_rotation(r).tolist(), "tvec": t.tolist()})
    finally:
        p.disconnect(client)
    doc = {"rig": rig.name, "board": {"cols": a.cols, "rows": a.rows, "square": a.square},
           "reference": 0, "cameras": [c.name for c in rig.cameras], "poses": records}
    (a.out / "poses.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    print(f"render_calibration: {a.poses} poses x {len(rig.cameras)} cameras in {a.out}")
    return 0


def quaternion(r: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix (Shepperd: stable at 180°)."""
    tr = np.trace(r)
    i = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
    if i == 0:
        w = np.sqrt(1 + tr) / 2
        q = [(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w]
    else:
        a = i - 1
        b, c = (a + 1) % 3, (a + 2) % 3
        v = np.sqrt(1 + r[a, a] - r[b, b] - r[c, c]) / 2
        q = [0.0, 0.0, 0.0, (r[c, b] - r[b, c]) / (4 * v)]
        q[a] = v
        q[b] = (r[b, a] + r[a, b]) / (4 * v)
        q[c] = (r[c, a] + r[a, c]) / (4 * v)
    return [float(x) for x in q]


if __name__ == "__main__":
    sys.exit(main())
