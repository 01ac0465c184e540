"""Real-time pacing of the physics against the wall clock (no I/O, no clock).

Simulation time t_sim maps to the wall clock as wall = base + t_sim. The
loop steps the physics while the next step's wall time has come, so steps
may run in batches (behind a camera render) but average the configured
rate. When the physics falls more than `max_lag` behind, the pacer counts an
overrun and rebases (the simulation then runs slower than real time rather
than racing to catch up); the real-time factor measures it.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Pacer:
    time_step: float = 1e-3
    max_lag: float = 0.05
    max_batch: int = 100          # steps per call before the loop serves other work
    base: float = 0.0
    sim_time: float = 0.0
    steps: int = 0
    overruns: int = 0
    last_overrun_lag: float = 0.0   # s behind the wall clock at the last overrun
    _window: list = field(default_factory=lambda: [None, 0.0])  # [wall, sim] at window start

    def start(self, wall: float) -> None:
        self.base = wall - self.sim_time
        self._window = [wall, self.sim_time]

    def wall_of(self, sim_time: float) -> float:
        return self.base + sim_time

    def lag(self, wall: float) -> float:
        """How far the physics is behind the wall clock, s."""
        return wall - self.wall_of(self.sim_time)

    def steps_due(self, wall: float) -> int:
        """Number of steps to run now (capped at max_batch); rebases on an overrun."""
        lag = self.lag(wall)
        if lag > self.max_lag:
            self.overruns += 1
            self.last_overrun_lag = lag
            self.base = wall - self.sim_time - self.time_step
            lag = self.time_step
        if lag < self.time_step:
            return 0
        return min(self.max_batch, int(lag / self.time_step + 1e-9))

    def stepped(self, n: int = 1) -> None:
        self.steps += n
        self.sim_time = self.steps * self.time_step

    def next_step_wall(self) -> float:
        return self.wall_of(self.sim_time + self.time_step)

    def real_time_factor(self, wall: float) -> float | None:
        """Simulated over wall seconds since the last call (None on the first call)."""
        w0, s0 = self._window
        self._window = [wall, self.sim_time]
        if w0 is None or wall <= w0:
            return None
        return (self.sim_time - s0) / (wall - w0)
