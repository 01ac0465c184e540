"""rig spy: per-channel statistics (model), the --once table, and the curses
view driven through tmux (issue 7 item 6)."""
import json
import shutil
import subprocess
import threading
import time

import lcm
import pytest

import rig
from rigcommon.config import REPO_ROOT, lcm_url
from rigtools.monitor.spy_model import SpyModel, message_fields

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def target(seq, x=0.0):
    m = rig.target_t()
    m.utime, m.seq, m.task, m.kind, m.n, m.value, m.velocity = seq, seq, "line", 1, 3, [x, 0.5, 0.1], [0.0] * 3
    return m.encode()


def test_model_rates_jitter_gaps_staleness_and_undecodable():
    model = SpyModel()
    t = 100.0
    for i in [0, 1, 2, 5, 6, 7, 8, 9, 10, 11]:           # seq 3 and 4 lost
        model.add("TARGET", target(i), t)
        t += 0.1 if i != 8 else 0.3                       # one late message: max interval 300 ms
    model.add("JUNK", b"\x00" * 20, t)
    rows = {r["channel"]: r for r in model.rows(t)}
    r = rows["TARGET"]
    assert r["count"] == 10 and r["lost"] == 2 and r["type"] == "target_t"
    assert r["min_ms"] == pytest.approx(100, abs=1e-6) and r["max_ms"] == pytest.approx(300, abs=1e-6)
    assert r["hz"] == pytest.approx(9 / 1.1, rel=1e-6) and not r["stale"]
    assert rows["JUNK"]["undecodable"] == 1
    assert model.rows(t + 5)[1]["stale"]                  # nothing for 5 s: stale
    fields = dict(message_fields(model.channels["TARGET"].last_message))
    assert fields["task"] == "line" and fields["value"] == "[0, 0.5, 0.1]"


def publish_until(done: threading.Event, rate=100):
    lc = lcm.LCM(lcm_url())
    i = 0
    while not done.is_set():
        lc.publish("TARGET", target(i, x=0.25))
        i += 1 if i != 40 else 3                          # a gap of 2
        time.sleep(1 / rate)


def test_once_reports_live_channels():
    # published until the spy has ended: its 2 s of listening start whenever its
    # start-up (imports) is done, which a loaded machine stretched past a second
    done = threading.Event()
    thread = threading.Thread(target=publish_until, args=(done,))
    thread.start()
    try:
        out = subprocess.run([RIG, "spy", "--once", "2", "--json"], capture_output=True, text=True, timeout=30)
    finally:
        done.set()
        thread.join()
    rows = {r["channel"]: r for r in json.loads(out.stdout)}
    assert rows["TARGET"]["count"] > 50 and 20 < rows["TARGET"]["hz"] < 200
    assert rows["TARGET"]["type"] == "target_t"


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_terminal_view_shows_fields_and_freezes(tmp_path):
    session = f"rigspy{int(time.time() * 1000) % 100000}"
    done = threading.Event()
    thread = threading.Thread(target=publish_until, args=(done,))
    thread.start()
    subprocess.run(["tmux", "new-session", "-d", "-s", session, "-x", "120", "-y", "40", RIG, "spy"], check=True)
    try:
        def screen():
            return subprocess.run(["tmux", "capture-pane", "-p", "-t", session], capture_output=True,
                                  text=True).stdout
        deadline = time.monotonic() + 10
        while "target_t" not in screen() and time.monotonic() < deadline:
            time.sleep(0.2)
        text = screen()
        assert "TARGET" in text and "target_t" in text and "[0.25, 0.5, 0.1]" in text
        subprocess.run(["tmux", "send-keys", "-t", session, " "], check=True)
        time.sleep(0.6)
        frozen = screen()
        assert "FROZEN" in frozen
        time.sleep(1.0)
        assert screen() == frozen                          # frozen: the counts stop moving
    finally:
        subprocess.run(["tmux", "send-keys", "-t", session, "q"])
        time.sleep(0.5)
        subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
        done.set()
        thread.join()


def test_log_statistics_of_a_compressed_log(tmp_path):
    """`rig spy --log` (issue 15): the table for a recorded log, plain or compressed, no bus needed."""
    plain = tmp_path / "run.lcmlog"
    log = lcm.EventLog(str(plain), "w", overwrite=True)
    for i in [0, 1, 2, 5, 6, 7, 8, 9, 10, 11]:               # seq 3 and 4 lost
        log.write_event(1_000_000 + 100_000 * i, "TARGET", target(i))
    log.close()
    packed = tmp_path / "run.lcmlog.zst"
    assert subprocess.run([RIG, "compress", str(plain), "-o", str(packed)], capture_output=True).returncode == 0
    rows = {}
    for path in (plain, packed):
        out = subprocess.run([RIG, "spy", "--log", str(path), "--json"], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        (rows[path.name],) = json.loads(out.stdout)
    assert rows["run.lcmlog"] == rows["run.lcmlog.zst"]
    r = rows["run.lcmlog.zst"]
    assert r["channel"] == "TARGET" and r["count"] == 10 and r["lost"] == 2 and r["type"] == "target_t"
    assert r["hz"] == pytest.approx(9 / 1.1) and r["min_ms"] == pytest.approx(100) and r["max_ms"] == pytest.approx(300)
