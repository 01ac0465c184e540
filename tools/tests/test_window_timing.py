"""A scored window is a real-time measurement only if nothing in the log says
otherwise: the simulator behind the wall clock (SIM_LAG), the host holding a
vCPU or its real-time threads (MACHINE_STALL), a camera below 90 % of its rate. Messages as the rig
encodes them."""
import rig
from rigtools.scoring.timing import WindowTiming

CAMERAS = {"CAMERA_LEFT": 30.0, "CAMERA_RIGHT": 30.0}


def window_with(frames_per_camera: int, *events) -> dict:
    w = WindowTiming(0, 1_000_000, cameras=dict(CAMERAS))
    for ch in CAMERAS:
        for _ in range(frames_per_camera):
            w.add(ch, b"")
    for channel, message in events:
        w.add(channel, message.encode())
    return w.summary()


def machine_stall(kind: int, cpu: int, seconds: float):
    m = rig.machine_stall_t()
    m.utime, m.cpu, m.kind, m.seconds, m.interval_s = 500_000, cpu, kind, seconds, 0.1
    return "MACHINE_STALL", m


def sim_lag(lag_s: float):
    m = rig.sim_lag_t()
    m.utime, m.lag_s, m.overruns = 500_000, lag_s, 1
    return "SIM_LAG", m


def test_a_window_at_full_rate_with_no_event_is_valid():
    s = window_with(30)
    assert s["valid"] and s["invalid_reasons"] == [] and s["camera_hz"] == {"CAMERA_LEFT": 30.0, "CAMERA_RIGHT": 30.0}
    assert s["machine_stalls"] == 0 and s["sim_lag_events"] == 0


def test_the_machine_stopping_a_vcpu_makes_the_window_invalid():
    s = window_with(30, machine_stall(rig.machine_stall_t.STOLEN, 1, 0.1),
                    machine_stall(rig.machine_stall_t.HELD, 0, 0.05), machine_stall(rig.machine_stall_t.HELD, 1, 0.052))
    assert not s["valid"] and s["machine_stalls"] == 3
    assert s["invalid_reasons"] == ["the host took a vCPU 1x (up to 100 ms)",
                                    "the kernel held a vCPU's real-time threads 2x (up to 52 ms)"]


def test_a_lagging_simulator_and_a_slow_camera_are_each_a_reason():
    s = window_with(26, sim_lag(0.08))          # 26 Hz < 27 Hz, 90 % of 30
    assert not s["valid"] and len(s["invalid_reasons"]) == 3
    assert s["invalid_reasons"][0].startswith("simulator behind the wall clock 1x (up to 80 ms)")
    assert window_with(27)["valid"]
