"""sim_arm: pybullet simulation of the rig below the CAN bus and the cameras."""
