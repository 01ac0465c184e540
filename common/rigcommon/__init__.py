"""Shared Python core of the rig: the one robot/camera description, kinematics,
camera models and the transport guard. No I/O beyond reading config files."""
