"""rig replay: speed, channel regex, offsets, loop, and the rule that commands
never reach a bus where a bridge is alive (issue 7 item 5)."""
import subprocess
import threading
import time

import lcm
import pytest

import rig
from rigcommon.config import REPO_ROOT, lcm_url

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def target(seq):
    m = rig.target_t()
    m.utime, m.seq, m.task, m.kind, m.n, m.value, m.velocity = seq, seq, "t", 1, 3, [0.0] * 3, [0.0] * 3
    return m.encode()


def command(seq):
    m = rig.joint_command_t()
    m.utime, m.seq, m.session, m.mode, m.n, m.value = seq, seq, 99, rig.joint_command_t.VELOCITY, 7, [0.0] * 7
    return m.encode()


def status(seq, session):
    m = rig.joint_status_t()
    m.utime, m.seq, m.session, m.bridge_state, m.message, m.n = seq, seq, session, rig.joint_status_t.OK, "", 1
    m.position = m.velocity = m.current = m.torque = m.command_received = m.command_applied = [0.0]
    m.module_state, m.command_mode = [2], 0
    m.last_command_seq = m.last_command_utime = m.last_features_seq = -1
    return m.encode()


@pytest.fixture()
def recorded(tmp_path):
    """Two seconds at 10 Hz: TARGET, ARM_STATUS of the recorded bridge, ARM_COMMAND."""
    path = tmp_path / "run.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i in range(20):
        t = 5_000_000 + 100_000 * i
        log.write_event(t, "TARGET", target(i))
        log.write_event(t + 1, "ARM_STATUS", status(i, session=7))
        log.write_event(t + 2, "ARM_COMMAND", command(i))
    log.close()
    return path


class Listener:
    def __init__(self, channels=("TARGET", "ARM_COMMAND")):
        self.lc = lcm.LCM(lcm_url())
        self.got = {ch: [] for ch in channels}
        for ch in channels:
            sub = self.lc.subscribe(ch, lambda c, data: self.got[c].append(
                (rig.target_t if c == "TARGET" else rig.joint_command_t).decode(data).seq))
            sub.set_queue_capacity(100000)

    def run_while(self, proc, timeout=30):
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            self.lc.handle_timeout(50)
        while self.lc.handle_timeout(200):
            pass
        assert proc.poll() is not None, "replay did not finish"
        return proc.returncode


def replay(*args):
    return subprocess.Popen([RIG, "replay", *map(str, args)], stderr=subprocess.PIPE, text=True)


def test_replays_every_event_in_order(recorded):
    listen = Listener()
    assert listen.run_while(replay(recorded, "--speed", "0")) == 0
    assert listen.got == {"TARGET": list(range(20)), "ARM_COMMAND": list(range(20))}


def test_replays_a_compressed_log(recorded):
    packed = recorded.with_name("run.lcmlog.zst")
    assert subprocess.run([RIG, "compress", str(recorded), "-o", str(packed)], capture_output=True).returncode == 0
    listen = Listener()
    assert listen.run_while(replay(packed, "-s", "4", "-c", "TARG.*", "--start", "0.5", "--end", "1.0")) == 0
    assert listen.got == {"TARGET": [5, 6, 7, 8, 9, 10], "ARM_COMMAND": []}


def test_channel_regex_and_offsets(recorded):
    listen = Listener()
    assert listen.run_while(replay(recorded, "-s", "4", "-c", "TARG.*", "--start", "0.5", "--end", "1.0")) == 0
    assert listen.got == {"TARGET": [5, 6, 7, 8, 9, 10], "ARM_COMMAND": []}


def test_loop_plays_again_until_stopped(recorded):
    listen = Listener()
    proc = replay(recorded, "-s", "10", "-c", "TARGET", "--loop")
    deadline = time.monotonic() + 20
    while len(listen.got["TARGET"]) < 45 and time.monotonic() < deadline:
        listen.lc.handle_timeout(50)
    proc.terminate()
    proc.wait(timeout=10)
    assert listen.got["TARGET"][:45] == (list(range(20)) * 3)[:45]


def test_commands_withheld_while_a_bridge_is_alive(recorded):
    stop = threading.Event()
    live = lcm.LCM(lcm_url())

    def bridge():                      # another process's bridge session on the live bus
        i = 0
        while not stop.is_set():
            live.publish("ARM_STATUS", status(i, session=12345))
            i += 1
            time.sleep(0.01)

    thread = threading.Thread(target=bridge, daemon=True)
    thread.start()
    try:
        listen = Listener()
        proc = replay(recorded, "--speed", "0")
        assert listen.run_while(proc) == 0
        assert listen.got == {"TARGET": list(range(20)), "ARM_COMMAND": []}
        assert "withholding ARM_COMMAND" in proc.stderr.read()
        listen = Listener()
        assert listen.run_while(replay(recorded, "--speed", "0", "--allow-commands")) == 0
        assert listen.got["ARM_COMMAND"] == list(range(20))
    finally:
        stop.set()
        thread.join()
