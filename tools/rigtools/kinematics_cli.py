"""rig fk --robot powercube7|vertical2 --q Q... : tip position in metres."""
from __future__ import annotations

import json
import sys

from rigcommon.config import load_rig


def add_arguments(parser) -> None:
    parser.add_argument("--robot", required=True, help="powercube7, vertical2 or a rig YAML file")
    parser.add_argument("--q", nargs="+", type=float, required=True, metavar="RAD",
                        help="joint angles, rad (7 for powercube7, 2 for vertical2)")


def run(args) -> int:
    rig = load_rig(args.robot)
    n = len(rig.joints)
    if len(args.q) != n:
        print(f"rig fk: {rig.name} has {n} joints, got {len(args.q)} values", file=sys.stderr)
        return 2
    print(json.dumps({"position": [float(v) for v in rig.robot.tip(args.q)]}))
    return 0
