"""Watching the bus: `rig spy`, a terminal lcm-spy of the running rig or of a
recorded log."""
