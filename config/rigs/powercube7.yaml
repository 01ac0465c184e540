# The 7-DOF PowerCube arm of Kumar & Behera 2010 (seed 1), its stereo cameras
# and tasks. The single description read by every process, C++ and Python.
# Units: metres, radians unless a key ends in _deg; seconds; pixels.
rig: powercube7
robot:
  kind: powercube7
  # Eq. (1) of seed 1 (y-equation typo d6 -> c6 fixed). As a standard DH chain:
  # a_i = 0, alpha = [+90, -90, +90, -90, +90, -90, 0] deg,
  # d = [d1, 0, d3, 0, d5, 0, d7], no joint offsets. Joint 7 is a roll about
  # the tool axis: it does not move the tip and is held for servoing.
  d1: 0.390
  d3: 0.370
  d5: 0.310
  d7: 0.2656
  # End-effector LED centre in the frame of link 7 (DH frame 7), m.
  led_offset: [0.0, 0.0, 0.0]
  led_radius: 0.012
  # Table 1: position limits (deg) and velocity limits (rad/s). Acceleration
  # and current limits and masses are not in the paper: plausible PowerCube
  # values (PR-series modules).
  joints:
    - {name: joint1, module_id: 1, min_deg: -160, max_deg: 160, max_velocity: 2.618, max_acceleration: 8.0, max_current: 8.0, torque_constant: 0.6, mass: 3.6}
    - {name: joint2, module_id: 2, min_deg: -95,  max_deg: 95,  max_velocity: 2.618, max_acceleration: 8.0, max_current: 8.0, torque_constant: 0.6, mass: 3.2}
    - {name: joint3, module_id: 3, min_deg: -160, max_deg: 160, max_velocity: 2.618, max_acceleration: 8.0, max_current: 6.0, torque_constant: 0.4, mass: 2.4}
    - {name: joint4, module_id: 4, min_deg: -50,  max_deg: 120, max_velocity: 2.618, max_acceleration: 8.0, max_current: 6.0, torque_constant: 0.4, mass: 2.0}
    - {name: joint5, module_id: 5, min_deg: -90,  max_deg: 90,  max_velocity: 2.618, max_acceleration: 8.0, max_current: 4.0, torque_constant: 0.3, mass: 1.5}
    - {name: joint6, module_id: 6, min_deg: -120, max_deg: 120, max_velocity: 4.189, max_acceleration: 10.0, max_current: 4.0, torque_constant: 0.2, mass: 1.0}
    - {name: joint7, module_id: 7, min_deg: -360, max_deg: 360, max_velocity: 6.283, max_acceleration: 12.0, max_current: 3.0, torque_constant: 0.1, mass: 0.5}
  # Joint configuration the arm is homed to / starts from in simulation, deg.
  home_deg: [-90, 30, 0, 100, 0, 40, 0]   # tip at (0, 0.47, 0.25) m

# Table 2: the Cartesian workspace seen by both cameras, m.
workspace:
  x: [-0.40, 0.40]
  y: [0.30, 0.80]
  z: [-0.15, 0.38]

# Two fixed eye-to-hand cameras. Pinhole + OpenCV distortion (k1 k2 p1 p2 k3).
# Extrinsics either {position, look_at, up} (world frame, m) or {rvec, tvec}
# (OpenCV: x_cam = R(rvec) x_world + tvec). Camera frame: x right, y down,
# z along the optical axis. Placed ~2.5 m from the workspace so that all of
# Table 2 is inside both images with >= 10 px margin; 1 px is 2.9–4.0 mm across
# the workspace (3.3 mm at its centre) and the views converge at 40 deg.
cameras:
  - name: left
    channel: CAMERA_LEFT
    width: 320
    height: 240
    pixel_format: RGB8
    rate_hz: 30
    fx: 760.0
    fy: 760.0
    cx: 159.5
    cy: 119.5
    distortion: [0, 0, 0, 0, 0]
    extrinsics: {position: [-0.9, 3.0, 0.6], look_at: [0.0, 0.55, 0.115], up: [0, 0, 1]}
  - name: right
    channel: CAMERA_RIGHT
    width: 320
    height: 240
    pixel_format: RGB8
    rate_hz: 30
    fx: 760.0
    fy: 760.0
    cx: 159.5
    cy: 119.5
    distortion: [0, 0, 0, 0, 0]
    extrinsics: {position: [0.9, 3.0, 0.6], look_at: [0.0, 0.55, 0.115], up: [0, 0, 1]}

# The LEDs: pure red end effector, pure green target. The target is virtual
# (light added to the images, never hidden): at convergence the two overlap,
# and the tracker's class-separated scores (R − B, G − B) measure both exactly.
# No channel can clip on the 20-grey backdrop (200 + 20 < 255).
leds:
  end_effector: {color: [200, 0, 0]}
  target: {color: [0, 200, 0], radius: 0.012}

# Section 7 of seed 1.
tasks:
  positioning:
    start: [-0.1, 0.55, 0.15]
    goal: [0.1, 0.75, 0.35]
    settle_error_px: 0.5     # settled when |e| stays below this ...
    settle_hold_s: 0.5       # ... for this long
    timeout_s: 30
    paper: {final_error_px: 0.24}                      # seed 1, simulation
  line:
    from: [0.3, 0.7, 0.05]
    to: [-0.2, 0.6, 0.28]
    speed_m_s: 0.02          # traverse speed (the paper gives none)
    paper: {rms_mm_min_norm: 0.7, rms_px_min_norm: 0.067, rms_mm_weighted: 1.3, rms_px_weighted: 0.27}
  ellipse:
    # x = a sin t, y = y0 + b cos t, z = z0; one revolution.
    a: 0.2
    b: 0.1
    y0: 0.5
    z0: 0.05
    period_s: 40
    paper: {rms_mm_min_norm: 0.68, rms_px_min_norm: 0.165, rms_mm_weighted: 0.62, rms_px_weighted: 0.164}
