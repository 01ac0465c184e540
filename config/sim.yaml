# sim_arm settings per rig (read with rigcommon.config.process_config("sim", rig)).
# Robots, cameras and LEDs come from config/rigs/<rig>.yaml; this file only
# holds how the simulator runs. Units: s, N·m, rad.
powercube7:
  time_step: 0.001            # physics step (1 kHz)
  max_lag: 0.05               # physics this far behind the wall clock: overrun, rebase
  # The PowerCube arm is velocity-servoed through ~100:1 gears: gravity is
  # invisible at the velocity level, and the config's k_t * max_current
  # (<= 4.8 N·m) could not hold the arm's weight. So no gravity, and a stiff
  # velocity motor; the reported current is the motor torque / k_t (clipped).
  gravity: false
  velocity_motor_torque: 300.0  # N·m per joint (null: k_t * max_current)
  hold_torque: 300.0          # brake torque of a halted/idle module, N·m
  # module watchdog (the rig's choice), s: a dead bridge stops the arm within ~0.1 s, and
  # a host stall of 50-55 ms (the kernel's real-time budget stopping every FIFO thread
  # of a full CPU, measured in CI) plus the cycle since the last refresh does not trip it
  watchdog_timeout: 0.08
  homing_time: 0.05           # homing takes this long (absolute encoders: no motion), s
  start_homed: false          # real modules power up without HOME_OK: the bridge homes them
  bus_bandwidth_model: true   # model the CAN bitrate (config/transport.yaml can.bitrate)
  initial_deg: null           # null: robot.home_deg
  spot_supersample: 4         # LED windows rendered at this factor (anti-aliasing)
  backdrop: [20, 20, 20]      # colour behind the scene (a dark lab curtain), RGB
  render_process: true        # render in a child process (keeps the CAN replies prompt)
  renderer: flat              # flat: OpenCV from the URDF's shapes, ~1 ms an image;
                              # tinyrenderer: pybullet's CPU renderer, 4-30 ms (any mesh)
  sensor:                     # optional image effects, all off by default
    noise_sigma: 0.0          # Gaussian noise, grey levels
    blur_sigma: 0.0           # Gaussian blur, px
    exposure: 1.0             # intensity gain
  seed: 0
vertical2:
  time_step: 0.001
  max_lag: 0.05
  gravity: true               # torque-driven: gravity and viscous friction act
  velocity_motor_torque: null # k_t * max_current (5 N·m)
  hold_torque: 20.0
  watchdog_timeout: 0.08
  homing_time: 0.05
  start_homed: false
  bus_bandwidth_model: true
  # Start pose: the tip at this centred image point (the tasks' start_px),
  # elbow branch from the rig config. initial_deg overrides it.
  initial_px: [80, 15]
  initial_deg: null
  spot_supersample: 4
  backdrop: [20, 20, 20]
  render_process: true
  renderer: flat
  sensor:
    noise_sigma: 0.0
    blur_sigma: 0.0
    exposure: 1.0
  seed: 0
