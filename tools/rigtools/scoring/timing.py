"""Was a scored window measured in real time? Judged from the run's own log.

A window is invalid when the simulator lagged the wall clock inside it
(SIM_LAG), the machine itself stopped a vCPU (MACHINE_STALL: the host took
it, or the kernel held its real-time threads), or a camera delivered less
than CAMERA_RATE_FRACTION of its configured rate (its frames as the logger received them). Beside that, what
the window's ARM_STATUS said of its own freshness: statuses the bridge
flagged STALE and the p99 age of the positions (ARM_STATUS_AGE). Rates and
ages come from the log, not from a process's opinion of itself.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import rig

CAMERA_RATE_FRACTION = 0.9


@dataclass
class WindowTiming:
    start_us: int
    end_us: int
    cameras: dict[str, float]                       # channel -> configured Hz
    frames: dict[str, int] = field(default_factory=dict)
    lag_events: list[float] = field(default_factory=list)  # lag_s of each
    machine_stalls: list[tuple[int, int, float]] = field(default_factory=list)  # (kind, vCPU, seconds) of each
    statuses: int = 0
    stale: int = 0
    ages_us: list[int] = field(default_factory=list)

    def contains(self, log_utime: int) -> bool:
        return self.start_us <= log_utime <= self.end_us

    def add(self, channel: str, data: bytes) -> None:
        if channel in self.cameras:
            self.frames[channel] = self.frames.get(channel, 0) + 1
        elif channel == "SIM_LAG":
            self.lag_events.append(rig.sim_lag_t.decode(data).lag_s)
        elif channel == "MACHINE_STALL":
            m = rig.machine_stall_t.decode(data)
            self.machine_stalls.append((m.kind, m.cpu, m.seconds))
        elif channel == "ARM_STATUS":
            self.statuses += 1
            self.stale += rig.joint_status_t.decode(data).bridge_state == rig.joint_status_t.STALE
        elif channel == "ARM_STATUS_AGE":
            self.ages_us.append(max(rig.joint_status_age_t.decode(data).position_age_us))

    def summary(self) -> dict:
        seconds = max(1e-6, (self.end_us - self.start_us) * 1e-6)
        rates = {ch: self.frames.get(ch, 0) / seconds for ch in self.cameras}
        reasons = []
        if self.lag_events:
            reasons.append(f"simulator behind the wall clock {len(self.lag_events)}x "
                           f"(up to {1e3 * max(self.lag_events):.0f} ms)")
        for kind, what in ((rig.machine_stall_t.STOLEN, "the host took a vCPU"),
                           (rig.machine_stall_t.HELD, "the kernel held a vCPU's real-time threads")):
            seconds = [s for k, _, s in self.machine_stalls if k == kind]
            if seconds:
                reasons.append(f"{what} {len(seconds)}x (up to {1e3 * max(seconds):.0f} ms)")
        for ch, hz in rates.items():
            if hz < CAMERA_RATE_FRACTION * self.cameras[ch]:
                reasons.append(f"{ch} at {hz:.1f} Hz (< {CAMERA_RATE_FRACTION:.0%} of {self.cameras[ch]:g} Hz)")
        ages = [a for a in self.ages_us if a >= 0]
        return {"valid": not reasons, "invalid_reasons": reasons,
                "camera_hz": {ch: round(hz, 2) for ch, hz in rates.items()},
                "sim_lag_events": len(self.lag_events),
                "machine_stalls": len(self.machine_stalls),
                "status_stale": self.stale, "statuses": self.statuses,
                "position_age_p99_ms": float(np.percentile(ages, 99)) / 1e3 if ages else None}


def windows_for(results: list[dict], rig_cfg) -> list[WindowTiming]:
    cameras = {cam.channel: cam.rate_hz for cam in rig_cfg.cameras}
    return [WindowTiming(*r["window_utime"], cameras=dict(cameras)) for r in results]
