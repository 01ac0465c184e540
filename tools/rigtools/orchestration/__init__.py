"""Starting, placing and stopping the rig's processes: the process table, the
pre-start checks, the launcher (`rig run`, `rig up`), the distributed rig over
network-namespace hosts (`rig run-distributed`) and its link-delay relay."""
