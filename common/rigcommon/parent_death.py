"""A child that dies with its parent (PR_SET_PDEATHSIG), even when the parent is
killed by SIGKILL, so no process of the rig is ever orphaned."""
from __future__ import annotations

import ctypes
import signal

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """In the child (a preexec_fn, or its first act): `sig` when the parent dies."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, sig)
