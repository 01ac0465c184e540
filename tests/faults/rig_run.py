"""A `rig run` under test, its processes, and the test's own record of the arm
(a second `rig log` on SIM_TRUTH and ARM_STATUS that no injected fault stops)."""
from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

import rig
from rigcommon import realtime
from rigcommon.config import REPO_ROOT, load_rig
from rig_processes import interrupt
from rigtools.messages import read_log

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def children(pid: int, launched: dict[str, list[str]]) -> dict[str, int]:
    """Process name -> pid of the launcher's children, told apart by the argv
    the launcher started each one with (`launched`: rig.json's "processes")."""
    found = {}
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1]) != pid:
                continue
            words = (proc / "cmdline").read_text().rstrip("\0").split("\0")
        except (OSError, ValueError, IndexError):
            continue
        kid = int(proc.name)
        for name, argv in launched.items():
            program, *rest = realtime.program_argv(argv)     # chrt and env exec the program
            head = words[:len(words) - len(rest)]          # PROGRAM, or `python PROGRAM` for an entry point
            if words[len(head):] == rest and Path(program).name in {Path(w).name for w in head}:
                found[name] = kid
    return found


class RigRun:
    def __init__(self, tmp: Path, *args: str):
        self.tmp = tmp
        self.truth_log = tmp / "arm.lcmlog"
        self.recorder = subprocess.Popen([RIG, "log", "--name", "logger-faults", "-o", str(self.truth_log),
                                          "-c", "^(SIM_TRUTH|ARM_STATUS)$"], stderr=subprocess.DEVNULL)
        time.sleep(1.0)
        self.proc = subprocess.Popen([RIG, "run", "--runs-dir", str(tmp / "runs"), "--no-report", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []

    def wait_for(self, text: str, timeout: float = 180) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line and self.proc.poll() is not None:
                break
            self.lines.append(line)
            if text in line:
                return
        err = self.proc.stderr.read() if self.proc.poll() is not None else ""
        self.abort()
        raise AssertionError(f"'{text}' never appeared:\n{''.join(self.lines[-30:])}\n{err[-3000:]}")

    def abort(self) -> None:
        """Stop the run and the recorder (a failed wait must not leave either running)."""
        for p in (self.proc, self.recorder):
            interrupt(p, timeout=30)

    def pid_of(self, name: str) -> int:
        launch = self.run_dir / "rig.json"
        found = children(self.proc.pid, json.loads(launch.read_text())["processes"]) if launch.exists() else {}
        if name not in found:      # the run ended early (a FAULT, a crash): say how
            self.abort()
            out, err = self.proc.communicate()
            raise AssertionError(f"{name} is not running (running: {sorted(found)}):\n"
                                 f"{''.join(self.lines[-20:])}{out[-2000:]}\n{err[-3000:]}")
        return found[name]

    def finish(self, timeout: float = 120) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        self.recorder.send_signal(signal.SIGINT)
        self.recorder.wait(timeout=30)
        return self.proc.returncode, "".join(self.lines) + out, err

    @property
    def run_dir(self) -> Path:
        return (self.tmp / "runs" / "latest").resolve()

    def truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """SIM_TRUTH as (utime s, q, qd)."""
        t, q, qd = [], [], []
        for e in read_log(self.truth_log, "^SIM_TRUTH$"):
            m = rig.sim_truth_t.decode(e.data)
            t.append(m.utime / 1e6)
            q.append(list(m.position))
            qd.append(list(m.velocity))
        return np.array(t), np.array(q), np.array(qd)


def limit_margin(q: np.ndarray, rig_name: str = "powercube7") -> float:
    joints = load_rig(rig_name).joints
    lo, hi = np.array([j.min for j in joints]), np.array([j.max for j in joints])
    return float(np.min(np.minimum(q - lo, hi - q))) if q.size else float("nan")


def time_to_rest(t, qd, since: float, still: float = 1e-3) -> tuple[float, float]:
    """(speed just before `since`, seconds from `since` until every joint is still)."""
    before = qd[t <= since]
    speed = float(np.abs(before[-1]).max()) if len(before) else float("nan")
    after = np.where((t > since) & (np.abs(qd).max(axis=1) < still))[0]
    return speed, (float(t[after[0]] - since) if len(after) else float("nan"))


def speed_ratio(qd: np.ndarray, rig_name: str = "powercube7") -> float:
    """Largest |q̇| / Table 1 limit over the record."""
    vmax = np.array([j.max_velocity for j in load_rig(rig_name).joints])
    return float(np.max(np.abs(qd) / vmax)) if qd.size else float("nan")


def motion_frames_after(can_log: Path, since: float) -> tuple[list[float], list[float]]:
    """Epoch times of the bridge's motion commands and of its HALT frames after `since`, from can.log."""
    import can

    from powercube import codec as c
    motions, halts = [], []
    for msg in can.LogReader(str(can_log)):
        if msg.timestamp <= since or msg.is_rx:
            continue
        try:
            req = c.decode_request(msg)
        except c.DecodeError:
            continue
        if isinstance(req, c.SetMotion):
            motions.append(msg.timestamp)
        elif isinstance(req, c.Command) and req.command == c.CMD_HALT:
            halts.append(msg.timestamp)
    return motions, halts
