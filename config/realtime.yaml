# Real-time scheduling of the rig's processes (SCHED_FIFO, `chrt -f`), as HIL
# rigs and ros2_control set-ups run their control loops. Higher runs first.
# Read by rigcommon.realtime; the launcher (and every test that starts a
# process the launcher's way) applies it when the OS allows it, records what
# each thread got in the run folder (realtime.json), and runs without it,
# saying so once, when it does not.
#
# The emulated modules stand in for hardware, which is never descheduled: the
# simulator's CAN service runs highest, then the bridge's cycle, the physics,
# then the per-frame work of the tracker and the controller, then the
# scenario (the target generator and judge) and the cameras. Everything not
# listed stays SCHED_OTHER: the logger's writer and compression threads,
# reports, model training.
fifo_priority:
  delay_relay: 85      # fault injection only (rig run-distributed --link-delay): it is the network
  sim_arm_can: 83      # sim_arm's module-bus thread, where the CAN interface has no file descriptor
                       # to wait on (udp_multicast and SocketCAN have one: the loop below serves them)
  arm_bridge: 80
  sim_arm: 78          # sim_arm's loop: the physics steps and the emulated modules between them,
                       # below the bridge. Above it, joint 2 of vertical2 ran up to 3 deg past the
                       # bridge's torque-mode wall (test_torque_limit, 2 of 6 runs; 0 of 6 below),
                       # and a physics thread catching up in batches beside the CAN thread kept the
                       # bridge off both CPUs for 15-33 ms at a time until the modules' watchdog
                       # tripped; a starved physics shows as SIM_LAG (the window is invalid), a
                       # starved bridge as a FAULT
  controller: 60
  vision_proc: 60
  rig: 50              # the launcher: its scenario publishes TARGET and scores the run; its
                       # children start SCHED_OTHER (SCHED_RESET_ON_FORK) unless listed here
  sim_arm_render: 40   # the simulator's render worker (a camera): below every control loop, above
                       # SCHED_OTHER, so a busy machine cannot take the cameras' frame rate
  logger_receive: 30   # rig_logger's receiving threads, its main one and liblcm's read thread (set by
                       # `rig log`): a busy machine must not make it lose what the rig said; its
                       # writer and zstd threads stay SCHED_OTHER
# Start SCHED_OTHER and raise themselves when their start-up is done (the
# render worker, a child of sim_arm, likewise once its scene is loaded):
# seconds of imports, URDF loading and homing at FIFO priority would fill a
# CPU's real-time budget (sched_rt_runtime_us, 95 %), and the kernel then
# stops every FIFO thread on that CPU for up to 50 ms, the modules' watchdog
# included (issue 13). The C++ processes start in milliseconds: chrt.
after_start_up: [sim_arm, arm_bridge]
lock_memory: true      # mlockall in sim_arm and arm_bridge: no page fault inside a cycle
