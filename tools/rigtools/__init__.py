"""The `rig` command (cli.py) and the rig's Python tools, by what they are for:
orchestration/ (starting and stopping the processes), logs/ (recording,
replaying, converting and cleaning up logs), monitor/ (rig spy), scoring/
(the papers' tasks, scores, reports and reproduction). messages.py and
models.py serve all of them."""
