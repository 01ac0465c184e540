"""The `rig` command and the rig's Python tools (launcher, logger, replay, spy,
scenario, report — added as the issues land)."""
