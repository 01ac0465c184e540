"""The PowerCube (M5) CAN protocol of the rig, shared by every side of the bus.

    powercube.ids     CAN identifiers: the id of a module's requests and replies,
                      the module and range of an id (the one place for id arithmetic)
    powercube.codec   frames: encoders, decoders, command/parameter/motion ids, bits
                      (pure, no I/O)
    powercube.canbus  opening a python-can bus the rig's way, frame wire time

See README.md beside this file.
"""
