"""Starting and stopping the rig's processes, each in its own process group
with its output in a file (openpilot's manager / procman, minus respawn)."""
from __future__ import annotations

import os
import signal
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from rigcommon.parent_death import die_with_parent


# numpy's OpenBLAS would start a spinning worker thread per core in every
# process, inheriting SCHED_FIFO; the rig's matrices are 7×7 at most.
SINGLE_THREADED_MATHS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


@dataclass
class ManagedProcess:
    name: str
    argv: list[str]
    log_path: Path
    stop_grace_s: float = 5.0
    env: dict | None = None
    proc: subprocess.Popen | None = field(default=None, repr=False)

    def start(self) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        out = open(self.log_path, "wb")
        env = {**(self.env if self.env is not None else os.environ), **SINGLE_THREADED_MATHS}
        self.proc = subprocess.Popen(self.argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, env=env, preexec_fn=die_with_parent)
        out.close()

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def exit_code(self) -> int | None:
        """None while running."""
        return None if self.proc is None else self.proc.poll()

    def stop(self) -> int | None:
        """SIGINT to the process group, a grace period, then SIGKILL."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self._signal_group(signal.SIGINT)
            try:
                self.proc.wait(timeout=self.stop_grace_s)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGKILL)
                self.proc.wait()
        else:
            self._signal_group(signal.SIGKILL)    # leftovers of a dead leader
        return self.proc.returncode

    def _signal_group(self, sig) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""
        return "\n".join(text.rstrip("\n").splitlines()[-lines:])


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"

