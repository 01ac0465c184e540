"""A scored window is a real-time measurement only if nothing in the log says
otherwise: the simulator behind the wall clock (SIM_LAG), the host holding a
vCPU (HOST_STEAL), a camera below 90 % of its rate. Messages as the rig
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


def host_steal(cpu: int, stolen_s: float):
    m = rig.host_steal_t()
    m.utime, m.cpu, m.stolen_s, m.interval_s = 500_000, cpu, stolen_s, 0.1
    return "HOST_STEAL", m


def sim_lag(lag_s: float):
    m = rig.sim_lag_t()
    m.utime, m.lag_s, m.overruns = 500_000, lag_s, 1
    return "SIM_LAG", m


def test_a_window_at_full_rate_with_no_event_is_valid():
    s = window_with(30)
    assert s["valid"] and s["invalid_reasons"] == [] and s["camera_hz"] == {"CAMERA_LEFT": 30.0, "CAMERA_RIGHT": 30.0}
    assert s["host_steal_events"] == 0 and s["sim_lag_events"] == 0


def test_the_host_holding_a_vcpu_makes_the_window_invalid():
    s = window_with(30, host_steal(1, 0.1))
    assert not s["valid"] and s["host_steal_events"] == 1
    assert s["invalid_reasons"] == ["the host held a vCPU 1x (up to 100 ms)"]


def test_a_lagging_simulator_and_a_slow_camera_are_each_a_reason():
    s = window_with(26, sim_lag(0.08))          # 26 Hz < 27 Hz, 90 % of 30
    assert not s["valid"] and len(s["invalid_reasons"]) == 3
    assert s["invalid_reasons"][0].startswith("simulator behind the wall clock 1x (up to 80 ms)")
    assert window_with(27)["valid"]
