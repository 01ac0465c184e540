"""rig log records every message at a high rate, writes its metadata sidecar
and counts sequence gaps (issue 7 item 4). Inside the private namespace."""
import json
import signal
import subprocess
import time

import lcm

import rig
from rigcommon.config import REPO_ROOT, lcm_url
from rigtools.messages import log_stats

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def start_logger(path, *extra):
    proc = subprocess.Popen([RIG, "log", "-o", str(path), *extra], stderr=subprocess.PIPE, text=True)
    lc = lcm.LCM(lcm_url())
    seen = []
    sub = lc.subscribe("PROCESS_STATUS", lambda ch, data: seen.append(rig.process_status_t.decode(data).name))
    deadline = time.monotonic() + 10
    while "logger" not in seen and time.monotonic() < deadline:   # ready: it publishes its heartbeat
        lc.handle_timeout(100)
    lc.unsubscribe(sub)
    assert "logger" in seen
    return proc, lc


def stop_logger(proc):
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return err


def target(seq):
    m = rig.target_t()
    m.utime, m.seq, m.task, m.kind, m.n = seq, seq, "t", rig.target_t.TASK_SPACE, 3
    m.value, m.velocity = [0.1 * seq, 0.0, 0.0], [0.0, 0.0, 0.0]
    return m.encode()


def test_logger_keeps_every_message_of_a_fast_burst(tmp_path):
    log = tmp_path / "burst.lcmlog"
    proc, lc = start_logger(log)
    n = 20000
    for i in range(n):                       # as fast as Python can publish
        lc.publish("TARGET", target(i))
    frame = rig.image_t()
    frame.width, frame.height, frame.row_stride, frame.pixel_format = 320, 240, 960, rig.image_t.RGB8
    frame.data = bytes(range(256)) * 900
    frame.size = len(frame.data)
    for i in range(60):                      # one second of two RGB cameras at 30 Hz
        frame.seq = i // 2
        lc.publish("CAMERA_LEFT" if i % 2 == 0 else "CAMERA_RIGHT", frame.encode())
        time.sleep(1 / 60)
    time.sleep(0.5)
    err = stop_logger(proc)
    stats = log_stats(log)
    assert stats.channels["TARGET"].count == n and stats.channels["TARGET"].lost == 0
    assert stats.channels["CAMERA_LEFT"].count == 30 and stats.channels["CAMERA_RIGHT"].count == 30
    meta = json.loads((tmp_path / "burst.lcmlog.json").read_text())
    assert meta["messages"]["TARGET"] == n and meta["lost"]["TARGET"] == 0
    assert meta["recv_buffer"]["ok"] and meta["recv_buffer"]["effective"] >= 2097152
    assert set(meta["config_hash"]) == {"powercube7", "vertical2"} and meta["git_revision"]
    assert "sequence gaps: none" in err


def test_logger_reports_sequence_gaps_and_filters_channels(tmp_path):
    log = tmp_path / "gaps.lcmlog"
    proc, lc = start_logger(log, "-c", "TARGET")
    for i in list(range(10)) + list(range(15, 20)):   # 5 lost
        lc.publish("TARGET", target(i))
    lc.publish("OTHER", target(0))
    time.sleep(0.3)
    err = stop_logger(proc)
    meta = json.loads((tmp_path / "gaps.lcmlog.json").read_text())
    assert meta["lost"] == {"TARGET": 5} and "OTHER" not in meta["messages"]
    assert "'TARGET': 5" in err


def test_log_is_readable_by_lcm_logplayer(tmp_path):
    log = tmp_path / "play.lcmlog"
    proc, lc = start_logger(log)
    for i in range(50):
        lc.publish("TARGET", target(i))
        time.sleep(0.002)
    time.sleep(0.3)
    stop_logger(proc)
    lc = lcm.LCM(lcm_url())
    got = []
    lc.subscribe("TARGET", lambda ch, data: got.append(rig.target_t.decode(data).seq))
    player = REPO_ROOT / ".venv" / "lib" / "python3.11" / "site-packages" / "bin" / "lcm-logplayer"
    proc = subprocess.Popen([str(player), "-s", "1", "-l", lcm_url(), str(log)])
    deadline = time.monotonic() + 10
    while len(got) < 50 and time.monotonic() < deadline:
        lc.handle_timeout(100)
    proc.wait(timeout=10)
    assert got == list(range(50))
