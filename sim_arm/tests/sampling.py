"""Random configurations for the sim_arm tests."""
import numpy as np


def random_joints(rig, rng):
    return np.array([rng.uniform(j.min, j.max) for j in rig.joints])


def in_workspace(rig, point) -> bool:
    return all(lo <= point[i] <= hi for i, (lo, hi) in
               enumerate(rig.workspace[a] for a in "xyz"))
