"""rig log records every message at a high rate, writes its metadata sidecar
and counts sequence gaps (issue 7 item 4); compressed by default, plain with
--raw, and back and forth with rig decompress / rig compress (issue 15).
Inside the private namespace."""
import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import lcm
import zstandard

import rig
from rigcommon.config import REPO_ROOT, lcm_url
from rigtools.logs.logfile import is_compressed
from rigtools.logs.recv_buffer import socket_recv_buffers, udp_socket_memory
from rigtools.messages import log_stats, read_log

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def start_logger(path, *extra):
    proc = subprocess.Popen([RIG, "log", "-o", str(path), *extra], stderr=subprocess.PIPE, text=True)
    lc = lcm.LCM(lcm_url())
    seen = []
    sub = lc.subscribe("PROCESS_STATUS", lambda ch, data: seen.append(rig.process_status_t.decode(data).name))
    deadline = time.monotonic() + 30        # a loaded 2-core machine starts Python slowly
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
    if os.geteuid() == 0:   # root (CI, tools/isolate) may force the buffer past net.core.rmem_max
        rmem_max = int(Path("/proc/sys/net/core/rmem_max").read_text())
        assert meta["recv_buffer"]["effective"] > 2 * rmem_max, meta["recv_buffer"]
        assert "forced past net.core.rmem_max" in err
        # its main thread and liblcm's read thread, which reads the socket; not the writer
        assert meta["realtime_threads"] == 2, meta
    assert set(meta["config_hash"]) == {"powercube7", "vertical2"} and meta["git_revision"]
    assert meta["kernel_drops"] == 0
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
    # the gap was made by the publisher, so the kernel dropped nothing at the logger
    assert meta["kernel_drops"] == 0 and "none dropped by the kernel" in err


def test_socket_memory_counts_datagrams_the_kernel_dropped():
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)   # the kernel's minimum: a few datagrams
    receiver.bind(("127.0.0.1", 0))
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with receiver, sender:
        for _ in range(200):                  # never read: all but the first few are dropped
            sender.sendto(b"x" * 512, receiver.getsockname())
        mine = [s for s in udp_socket_memory(os.getpid()) if s.get("rb", 0) <= 8192]
        assert mine and sum(s["d"] for s in mine) > 150
        assert socket_recv_buffers(os.getpid())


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


def camera_frame(seq):
    frame = rig.image_t()
    frame.utime, frame.seq, frame.width, frame.height, frame.row_stride = seq, seq, 320, 240, 960
    frame.pixel_format, frame.data = rig.image_t.RGB8, bytes(range(256)) * 900
    frame.size = len(frame.data)
    return frame.encode()


def test_compressed_log_keeps_everything_and_decompresses_to_a_plain_log(tmp_path):
    log = tmp_path / "burst.lcmlog.zst"
    proc, lc = start_logger(log)
    n = 20000
    for i in range(n):
        lc.publish("TARGET", target(i))
    for i in range(60):
        lc.publish("CAMERA_LEFT" if i % 2 == 0 else "CAMERA_RIGHT", camera_frame(i // 2))
        time.sleep(1 / 60)
    time.sleep(0.5)
    err = stop_logger(proc)
    assert is_compressed(log) and "sequence gaps: none" in err
    stats = log_stats(log)                              # read straight from the compressed file
    assert stats.channels["TARGET"].count == n and stats.channels["TARGET"].lost == 0
    assert stats.channels["CAMERA_LEFT"].count == 30 and stats.channels["CAMERA_RIGHT"].count == 30
    meta = json.loads((tmp_path / "burst.lcmlog.json").read_text())
    assert meta["compression"].startswith("zstd") and meta["messages"]["TARGET"] == n
    assert meta["bytes"] == log.stat().st_size < 0.2 * (n * 60 + 60 * 230_000)
    # `rig decompress`: the plain log, byte for byte what zstd itself decompresses, read by liblcm
    plain = tmp_path / "burst.lcmlog"
    out = subprocess.run([RIG, "decompress", str(log)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    with open(log, "rb") as f:
        assert plain.read_bytes() == zstandard.ZstdDecompressor().stream_reader(f).read()
    events = list(lcm.EventLog(str(plain), "r"))
    seqs = [rig.target_t.decode(e.data).seq for e in events if e.channel == "TARGET"]
    assert seqs == list(range(n)) and sum(e.channel.startswith("CAMERA") for e in events) == 60
    assert [e.timestamp for e in events] == [e.timestamp for e in read_log(log)]
    # and back: `rig compress` gives a log that reads the same
    again = tmp_path / "again.lcmlog.zst"
    assert subprocess.run([RIG, "compress", str(plain), "-o", str(again)]).returncode == 0
    assert [(e.channel, e.data) for e in read_log(again)] == [(e.channel, e.data) for e in events]


def test_raw_flag_keeps_a_plain_log(tmp_path):
    proc = subprocess.Popen([RIG, "log", "--raw", "-o", str(tmp_path / "x.lcmlog.zst")], stderr=subprocess.PIPE,
                            text=True)
    assert proc.wait(timeout=30) == 2 and "--raw" in proc.stderr.read()
    log = tmp_path / "raw.lcmlog"
    proc, lc = start_logger(log, "--raw")
    for i in range(20):
        lc.publish("TARGET", target(i))
    time.sleep(0.3)
    stop_logger(proc)
    assert not is_compressed(log)
    assert [rig.target_t.decode(e.data).seq for e in lcm.EventLog(str(log), "r") if e.channel == "TARGET"] \
        == list(range(20))


def test_killed_logger_leaves_a_readable_compressed_log(tmp_path):
    """SIGKILL of rig_logger itself: the zstd stream is flushed every second, so
    what came before the last flush is readable; nothing after it is garbage."""
    log = tmp_path / "killed.lcmlog.zst"
    binary = REPO_ROOT / "build" / "tools" / "logger" / "rig_logger"
    proc = subprocess.Popen([str(binary), "--lcm-url", lcm_url(), "--output", str(log), "--zstd", "3"],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    lc = lcm.LCM(lcm_url())
    for i in range(100):
        lc.publish("TARGET", target(i))
    lc.publish("CAMERA_LEFT", camera_frame(0))
    time.sleep(2.5)                                     # past the once-a-second flush
    proc.kill()
    proc.wait()
    got = [e.channel for e in read_log(log)]
    assert got == ["TARGET"] * 100 + ["CAMERA_LEFT"]
