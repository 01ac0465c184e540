"""vision_proc as a process on a real LCM bus (inside tools/isolate): frames
rendered by pybullet in, VISION_FEATURES and PROCESS_STATUS out; and replay
through LCM's file:// provider, twice, bit-identical apart from the stamps."""
from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import lcm
import numpy as np
import pytest

import rig
from rigcommon.config import load_rig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from led_scene import LedScene  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("VISION_PROC_BIN", ROOT / "build" / "vision_proc" / "vision_proc"))
URL = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=2097152"
PERIOD_US = 33333


def require_binary():
    if not BINARY.exists():
        pytest.fail(f"{BINARY} is not built: run `make build` (or set VISION_PROC_BIN)")


def path_point(k: int):
    """End-effector and target positions of frame k (a slow arc in the workspace)."""
    t = 0.15 * k
    ee = np.array([0.2 * math.sin(t), 0.55 + 0.1 * math.cos(t), 0.05 + 0.1 * t / 3])
    target = np.array([-0.1, 0.65, 0.25])
    return ee, target


@pytest.fixture(scope="module")
def powercube7():
    return load_rig("powercube7")


@pytest.fixture(scope="module")
def frames(powercube7):
    """(camera index, channel, image_t, true ee, true target, ee visible) in publish order."""
    scene = LedScene(powercube7)
    out = []
    try:
        for k in range(16):
            ee, target = path_point(k)
            visible = k != 5                        # frame 5: end-effector LED hidden
            scene.place(ee, target, ee_visible=visible)
            for c, cam in enumerate(powercube7.cameras):
                if k == 9 and c == 1:
                    continue                        # frame 9 of the right camera is lost
                img = scene.image(cam, 1_700_000_000_000_000 + k * PERIOD_US + 300 * c, k)
                out.append((c, cam.channel, img, ee, target, visible))
    finally:
        scene.close()
    return out


def start(args, **kw):
    return subprocess.Popen([str(BINARY), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.communicate()


def check_features(msgs, frames, cameras):
    """Every published message against the truth of its source frames."""
    truth = {(c, img.seq): (ee, target, vis) for c, _, img, ee, target, vis in frames}
    errors = []
    for m in msgs:
        for c in range(m.n_cameras):
            if m.source_seq[c] < 0:
                assert not m.ee_valid[c] and math.isnan(m.ee[2 * c])
                continue
            ee, target, visible = truth[(c, m.source_seq[c])]
            assert m.ee_valid[c] == visible, (m.seq, c)
            if not visible:
                assert math.isnan(m.ee[2 * c]) and m.ee_area[c] == 0
            else:
                errors.append(np.hypot(*(np.array(m.ee[2 * c:2 * c + 2]) - cameras[c].project(ee))))
            assert m.target_valid[c]
            errors.append(np.hypot(*(np.array(m.target[2 * c:2 * c + 2]) - cameras[c].project(target))))
    return np.array(errors)


def test_process_tracks_rendered_leds_over_lcm(powercube7, frames):
    require_binary()
    lc = lcm.LCM(URL)
    features, statuses = [], []
    lc.subscribe("VISION_FEATURES", lambda ch, data: features.append(rig.vision_features_t.decode(data)))
    lc.subscribe("PROCESS_STATUS", lambda ch, data: statuses.append(rig.process_status_t.decode(data)))
    proc = start(["--rig", "powercube7", "--lcm-url", URL])
    try:
        deadline = time.monotonic() + 10
        while not statuses and time.monotonic() < deadline:
            lc.handle_timeout(100)
        assert statuses, "vision_proc sent no PROCESS_STATUS"
        bad = rig.image_t.decode(frames[6][2].encode())   # left frame 3 again, truncated
        bad.data = bad.data[:1000]
        bad.size = 1000
        for i, (_, channel, img, *_rest) in enumerate(frames):
            lc.publish(channel, img.encode())
            if i == 6:
                lc.publish("CAMERA_LEFT", bad.encode())  # truncated frame
            time.sleep(0.02)
            while lc.handle_timeout(0) > 0:
                pass
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not any(s.errors >= 1 and s.rx >= 32 for s in statuses):
            lc.handle_timeout(100)
    finally:
        out, err = stop(proc)
    while lc.handle_timeout(200) > 0:   # the final STOPPING status
        pass
    assert proc.returncode == 0, err
    assert "bad image skipped" in err and "truncated data" in err, err

    # 16 left and 15 right frames: 15 pairs and left frame 9 alone, sent
    # unpaired when left frame 10 shows its partner is lost. The truncated
    # frame produces nothing.
    paired = [m for m in features if m.paired]
    unpaired = [m for m in features if not m.paired]
    assert len(paired) == 15, [(m.seq, m.paired, list(m.source_seq)) for m in features]
    assert [list(m.source_seq) for m in unpaired] == [[9, -1]]
    assert all(m.source_seq[0] == m.source_seq[1] for m in paired)
    assert [m.seq for m in features] == list(range(len(features)))
    errors = check_features(features, frames, powercube7.cameras)
    print(f"feature error vs projection: mean {errors.mean():.4f} px, max {errors.max():.4f} px, n {errors.size}")
    assert errors.max() < 0.2 and errors.mean() < 0.05
    tri = [m for m in paired if m.has_triangulation]
    assert tri
    for m in tri:
        ee, target, _ = next((e, t, v) for c, _, img, e, t, v in frames if c == 0 and img.seq == m.source_seq[0])
        assert np.linalg.norm(np.array(m.ee_xyz) - ee) < 0.003
        assert np.linalg.norm(np.array(m.target_xyz) - target) < 0.003

    last = statuses[-1]
    counters = dict(zip(last.counter_name, last.counter_value))
    metrics = dict(zip(last.metric_name, last.metric_value))
    assert last.name == "vision_proc" and last.state == rig.process_status_t.STOPPING
    assert last.rx == len(frames) + 1 and last.errors == 1 and last.tx == len(features)
    assert counters["bad_images"] == 1 and counters["pairing_failures"] == 1 and counters["seq_gaps"] == 1
    assert counters["frames_left"] == 17 and counters["frames_right"] == 15
    assert counters["end_effector_not_found"] == 2
    assert "processing_mean_us" in metrics and "processing_max_us" in metrics


def write_log(path: Path, frames):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i, (_, channel, img, *_rest) in enumerate(frames):
        log.write_event(1_000_000 + i * 16000, channel, img.encode())
    log.close()


def read_features(path: Path):
    return [rig.vision_features_t.decode(e.data) for e in lcm.EventLog(str(path), "r") if e.channel == "VISION_FEATURES"]


def test_replay_is_deterministic(tmp_path, powercube7, frames):
    require_binary()
    log = tmp_path / "in.lcmlog"
    write_log(log, frames)
    runs = []
    for n in range(2):
        out = tmp_path / f"out{n}.lcmlog"
        proc = start(["--rig", "powercube7", "--lcm-url", f"file://{log}?speed=0",
                      "--publish-url", f"file://{out}?mode=w"])
        try:
            proc.wait(timeout=30)
        finally:
            stdout, err = stop(proc)
        assert proc.returncode == 0, err
        msgs = read_features(out)
        for m in msgs:
            m.utime, m.processing_ns = 0, 0
        runs.append([m.encode() for m in msgs])
    assert len(runs[0]) == 16   # 15 pairs and left frame 9 alone
    assert runs[0] == runs[1]
    msgs = [rig.vision_features_t.decode(b) for b in runs[0]]
    errors = check_features(msgs, frames, powercube7.cameras)
    assert errors.max() < 0.2
