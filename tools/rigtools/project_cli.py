"""rig project --camera NAME --point X Y Z : pixel of a world point."""
from __future__ import annotations

import json
import sys

from rigcommon.config import RIG_NAMES, load_rig


def add_arguments(parser) -> None:
    parser.add_argument("--camera", required=True,
                        help="camera name (left, right, camera) or RIG:NAME, e.g. powercube7:left")
    parser.add_argument("--point", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"),
                        help="world point, m")
    parser.add_argument("--rig", help="rig to look the camera up in (default: any rig that has it)")


def run(args) -> int:
    rig_name, _, cam_name = args.camera.rpartition(":")
    candidates = [rig_name or args.rig] if (rig_name or args.rig) else list(RIG_NAMES)
    found = []
    for name in candidates:
        rig = load_rig(name)
        found += [cam for cam in rig.cameras if cam.name == cam_name]
    if len(found) != 1:
        known = [f"{n}:{c.name}" for n in RIG_NAMES for c in load_rig(n).cameras]
        why = "no camera" if not found else "more than one camera"
        print(f"rig project: {why} named '{cam_name}'; known: {', '.join(known)}", file=sys.stderr)
        return 2
    cam = found[0]
    pc = cam.to_camera(args.point)
    if pc[2] <= 0:
        print(f"rig project: the point is behind camera '{cam.name}'", file=sys.stderr)
        return 2
    print(json.dumps({"pixel": [float(v) for v in cam.project(args.point)]}))
    return 0
