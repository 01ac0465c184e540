# arm_bridge settings per rig (robot limits themselves live in config/rigs/*.yaml).
# Times in seconds. Read with rigcommon.config.process_config("bridge", rig).
powercube7:
  cycle_hz: 100               # control cycle = ARM_STATUS rate
  ack_wait_fraction: 0.6      # wait at most this part of a cycle for the acks
  module_timeout_s: 0.1       # no reply from a module for this long -> FAULT (the emulator on a
                              # loaded 2-core machine can be descheduled for 60+ ms)
  command_timeout_s: 0.1      # bridge watchdog: no valid command -> zero velocity/current
  staleness_s: 0.5            # commands whose utime is older than this are rejected
  start_guard_s: 0.25         # Drake's start guard after the first status
  joint_limit_margin_deg: 2.0 # decelerate to stop this far inside the Table 1 limits
  velocity_scale: 1.0         # fraction of the Table 1 velocity limits allowed
  current_scale: 1.0          # fraction of max_current allowed
  limit_braking_gain: 5.0     # A per rad/s, current mode, moving outwards inside the margin
  limit_deceleration_fraction: 0.5  # plan limit stops at this part of max_acceleration
  velocity_filter: 0.3        # low-pass weight of the position-difference velocity estimate
  poll: [velocity, current]   # parameters polled round-robin (0x41, 0x4D)
  polls_per_cycle: 14         # 7 modules x 2 parameters: every value every cycle
  state_poll_period_s: 0.1    # full state word (0x27) of every module this often
  watchdog_refresh_s: 0.01    # module watchdog broadcast period: 5 refreshes lost in a row before the 0.06 s watchdog (config/sim.yaml) trips
  startup_timeout_s: 0.1      # per startup request
  startup_retries: 3
  homing_timeout_s: 10.0
  limit_check_tolerance: 1.0e-4  # module limits must equal config within this (rad, rad/s, A)
  traffic_period_s: 0.0       # CAN_TRAFFIC: one batch per cycle
vertical2:
  cycle_hz: 1000
  # At 1 kHz the acks are not awaited for long: one that misses the window is
  # used at the start of the next cycle (position one cycle old).
  ack_wait_fraction: 0.3
  module_timeout_s: 0.1
  command_timeout_s: 0.1
  staleness_s: 0.5
  start_guard_s: 0.25
  joint_limit_margin_deg: 5.0
  velocity_scale: 1.0
  current_scale: 1.0
  limit_braking_gain: 5.0
  limit_deceleration_fraction: 0.5
  velocity_filter: 0.2
  poll: [velocity]            # current is the applied command; velocity polled one module per cycle
  polls_per_cycle: 1          # a 1 Mbit/s bus carries ~1.3 ms of frames per 2-module cycle otherwise
  state_poll_period_s: 0.1
  watchdog_refresh_s: 0.01
  startup_timeout_s: 0.1
  startup_retries: 3
  homing_timeout_s: 10.0
  limit_check_tolerance: 1.0e-4
  traffic_period_s: 0.01      # CAN_TRAFFIC in 10 ms batches: an LCM publish costs ~0.1 ms here
