# arm_bridge settings per rig (robot limits themselves live in config/rigs/*.yaml).
# Times in seconds. Read with rigcommon.config.process_config("bridge", rig).
powercube7:
  cycle_hz: 100               # control cycle = ARM_STATUS rate
  ack_wait_fraction: 0.8      # acks and poll replies awaited until 8 ms into the cycle (~3.5 ms of frames
                              # on the 1 Mbit/s bus: 7 motions, 7 acks, 7 polls and replies, a refresh)
  module_timeout_s: 0.1       # no reply from a module for this long -> FAULT (the emulator on a
                              # loaded 2-core machine can be descheduled for 60+ ms)
  command_timeout_s: 0.1      # bridge watchdog: no valid command -> zero velocity / hold (torque, current, position)
  staleness_s: 0.5            # commands whose utime is older than this are rejected
  start_guard_s: 0.25         # Drake's start guard after the first status
  joint_limit_margin_deg: 2.0 # decelerate to stop this far inside the Table 1 limits
  velocity_scale: 1.0         # fraction of the Table 1 velocity limits allowed
  current_scale: 1.0          # fraction of max_current allowed
  limit_braking_gain: 5.0     # A per rad/s, current mode, moving outwards inside the margin
  limit_deceleration_fraction: 0.5  # plan limit stops at this part of max_acceleration
  limit_reaction_s: 0.03      # current/torque mode: brake as if the next cycle came this late (see vertical2)
  velocity_window_s: 0.02     # velocity from the motion acks' positions over this window
  # Parameters polled round-robin (0x41 velocity, 0x4D current). The velocity comes from the motion
  # acks' positions: polling it too was 7 more requests and replies a cycle, ~1400 frames/s that
  # the emulator and the bridge each receive and decode (a third of the rig's CAN traffic).
  poll: [current]
  polls_per_cycle: 7          # 7 modules x 1 parameter: every value every cycle
  state_poll_period_s: 0.1    # full state word (0x27) of every module this often (one module at a time)
  module_watchdog_s: 0.08     # the modules' watchdog timeout (emulated: config/sim.yaml watchdog_timeout);
                              # refreshed every cycle, so 7 cycles lost in a row before it trips
  max_value_age_s: 0.015      # a published value older than this, or a cycle this late: ARM_STATUS STALE
  startup_timeout_s: 0.1      # per startup request
  startup_retries: 3
  homing_timeout_s: 10.0
  limit_check_tolerance: 1.0e-4  # module limits must equal config within this (rad, rad/s, A)
  traffic_period_s: 0.0       # CAN_TRAFFIC: one batch per cycle
vertical2:
  cycle_hz: 1000
  # An ack that misses the window is read at the start of the next cycle
  # (its age is published on ARM_STATUS_AGE).
  ack_wait_fraction: 0.9      # acks awaited until 0.9 ms into the cycle (2 FCUR + 2 acks: ~0.5 ms of wire)
  module_timeout_s: 0.1
  command_timeout_s: 0.1
  staleness_s: 0.5
  start_guard_s: 0.25
  joint_limit_margin_deg: 5.0
  velocity_scale: 1.0
  current_scale: 1.0
  limit_braking_gain: 5.0
  limit_deceleration_fraction: 0.5
  # Torque mode brakes as if the next cycle (or the brake command's arrival) came 30 ms late: 0 braked at
  # the last moment, and a fresh-clone CI run (2026-12-24, one core busy, no machine stall named) took
  # joint 2 from 3.5 rad/s through the whole 5 deg margin to 0.03 deg past its soft limit (the margin is
  # 25 ms at that speed). 30 ms is the machine-stall threshold (rigcommon.machine_stall); with the margin
  # a cycle 55 ms late still stops inside, above the kernel's 49-54 ms holds measured on 2026-12-17.
  limit_reaction_s: 0.03
  velocity_window_s: 0.01     # velocity from the acks' positions over 10 ms (its age: half of it;
                              # over 4 ms, acks bunched by a late wake-up gave 2.8x the true speed)
  # Velocity from the acks' positions and arrival times; current is the applied
  # command. A cycle is then 2 FCUR + a watchdog refresh + 2 acks, ~0.6 ms on a
  # 1 Mbit/s bus; polling velocity too made it ~0.8 ms and half the acks late.
  poll: []
  polls_per_cycle: 0
  state_poll_period_s: 0.1
  module_watchdog_s: 0.08
  max_value_age_s: 0.003      # 3 cycles
  startup_timeout_s: 0.1
  startup_retries: 3
  homing_timeout_s: 10.0
  limit_check_tolerance: 1.0e-4
  traffic_period_s: 0.01      # CAN_TRAFFIC in 10 ms batches: an LCM publish costs ~0.1 ms here
