# The 2-DOF arm moving in a vertical plane of Loreto & Garrido (seed 2), its
# camera and tasks. Units: metres, radians, seconds, pixels, kg.
rig: vertical2
robot:
  kind: vertical2
  # Both links in the world x–z plane (y = 0); joint axes along world y; gravity
  # along -z. q1 is measured from the world +x axis towards +z, q2 relative to
  # link 1 (relative joint angles).
  l1: 0.21
  l2: 0.21
  gravity: 9.81
  # Link masses (motor of joint 2 included in link 1), centres of mass along
  # the links, inertias about the centre of mass, kg·m². Chosen so that the
  # gravity torque at the start pose (1.06, 0.32 N·m) is 2.6x the largest PD torque of a
  # 15 px error (0.4 N·m): PD alone leaves a visible steady-state error.
  # Inertia about the centre of mass: the bar's m l²/12 plus the geared motor's
  # rotor inertia reflected through the gear (0.02 kg·m²; a PowerCube rotor of ~1e-5 kg·m² behind a
  # 1:100 gear reflects ~0.1 kg·m², so this is on the light side for a
  # PowerCube-sized drive), lumped into the link it turns. Without it the
  # light second link oscillates against the loop delays at Kd = 0.3.
  links:
    - {mass: 0.65, com: 0.105, inertia: 0.0264}
    - {mass: 0.40, com: 0.105, inertia: 0.0215}
  # PowerCube modules in current (torque) mode: torque = k_t * current.
  # viscous_friction (N·m·s/rad) is that of a geared drive: 0.2 damps joint 2
  # against the 20–60 ms visual delay; with 0.02 about one square-wave run in
  # five burst into a joint-2 oscillation above the velocity limit (gravity
  # steady state is unchanged: the friction vanishes at rest).
  joints:
    - {name: joint1, module_id: 1, min_deg: -170, max_deg: 170, max_velocity: 6.0, max_acceleration: 40.0, max_current: 10.0, torque_constant: 0.5, viscous_friction: 0.2}
    - {name: joint2, module_id: 2, min_deg: -170, max_deg: 170, max_velocity: 6.0, max_acceleration: 40.0, max_current: 10.0, torque_constant: 0.5, viscous_friction: 0.2}
  led_radius: 0.008
  # Elbow branch for the start pose: q2 < 0 ("elbow up").
  elbow: up

# One fixed camera, optical axis normal to the arm's plane through the first
# joint axis. It looks along -y from y = +1 m, with image +u = world +x and
# image +v = world +z, so that R(theta) = I between image and robot frame
# (the picture appears upside-down to a person, as the seed's screen frame).
# 300 px/m in the plane (alpha*h of seed 2).
cameras:
  - name: camera
    channel: CAMERA
    width: 320
    height: 240
    pixel_format: RGB8
    rate_hz: 50
    fx: 300.0
    fy: 300.0
    cx: 159.5
    cy: 119.5
    distortion: [0, 0, 0, 0, 0]
    extrinsics: {position: [0.0, 1.0, 0.0], look_at: [0.0, 0.0, 0.0], up: [0, 0, -1]}

# Seed 2 works in centred pixel coordinates x_s = (u - cx, v - cy) with the
# image origin at the first joint axis and R(theta) mapping robot to image axes.
image_frame:
  origin_px: [159.5, 119.5]
  rotation: [[1, 0], [0, 1]]

leds:
  end_effector: {color: [200, 0, 0]}

tasks:
  square-x:
    # x1* = square wave of 15 px amplitude at 0.15 Hz centred at 80 px, x2* = 15.
    axis: 0
    center_px: [80, 15]
    amplitude_px: 15
    frequency_hz: 0.15
    start_px: [80, 15]
    duration_s: 20
  square-y:
    axis: 1
    center_px: [80, 15]
    amplitude_px: 15
    frequency_hz: 0.15
    start_px: [80, 15]
    duration_s: 20
