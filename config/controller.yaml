# Settings of the controller process and of the KSOM tools (ksom_train,
# ksom_analyze), keyed by rig. Robot, camera and task numbers live in
# config/rigs/<rig>.yaml; only controller choices are here. Every key is
# required (this file is the only copy of these numbers). The KSOM model is not
# configured here: `rig run` trains and caches it under build/models/ by the
# hash of the rig and this file and passes it as `controller --model`.
powercube7:
  law: ksom                      # ksom | ibvs-global | ibvs-local
  # Proportional gain of θ̇ = Kp (ΣhA) e, s⁻¹. Seed 1 §7.2 gives Kp = 0.05 at
  # 0.1 s sampling: read literally a 20 s time constant (kp_paper, `--kp paper`);
  # read per sample (Δθ = Kp ΣhA e every 0.1 s) it is 0.5 s⁻¹. The default
  # 3 s⁻¹ (0.33 s time constant) is stable at 30 Hz features with ~40 ms
  # delay (measured: positioning 0.047 px, settled in 2.4 s); 8 s⁻¹ diverged.
  # The gain of the ibvs laws and of the paper-literal ksom law (--ksom-paper);
  # the configured ksom law has its own (ksom.servo.kp).
  kp: 3.0
  kp_paper: 0.05
  # Feed-forward of the target's image velocity: θ̇ = ΣhA (u̇_t + Kp e) (`--no-feed-forward`: off).
  feed_forward: true
  feed_forward_smoothing: 0.3    # low-pass factor of the u̇_t estimate per feature message (1 = raw)
  # A target image speed above this (|Δu_t| / Δt between two feature messages, px/s) is a jump to a new
  # set point (the scenario's next task): nothing fed forward (a step's derivative is an impulse: 0.3 ×
  # ~3000 px/s for a 100 px jump), and the law's integral restarts. The tasks move the target at ≤ 20 px/s.
  set_point_jump_px_s: 100
  # Features whose newest source image is older than this, relative to the
  # VISION_FEATURES utime, or that are invalid/unpaired: zero velocity.
  stale_after_s: 0.5
  # ibvs laws need the joints; ARM_STATUS older than this (relative to the features): zero velocity.
  status_stale_after_s: 0.5
  # The target LED hidden in one camera (the arm in front of it) while the other
  # still sees it: that camera's last sighting stands in for this long, so the arm
  # moves on instead of stopping where it hides the LED (0: hold at once).
  target_memory_s: 0.5
  # ... but only while the target the other camera sees stays within this many px of
  # where it was at that sighting: further, the goal moved (a new set point) and the
  # old sighting is another goal's. The tasks' targets moved at most 4.7 px in 0.5 s
  # (make reproduce's logs, 2026-12-25: the ellipse); a set point jumps tens to hundreds.
  target_memory_max_shift_px: 10
  # Of each joint's max_velocity (config/rigs). Not 1: a command at the limit itself left the simulated
  # joint 1.000036x over it (make reproduce, 2026-12-17, random positionings that saturate the speed).
  velocity_limit_fraction: 0.99
  ksom:
    lattice: [7, 7, 7]
    weights: [1, 1, 1, 1, 1, 1]  # W (joints 1-6); the weighted map of seed 1: [1, 1, 100, 1, 1, 1]
    servo_sigma: 0.5             # neighbourhood of the servo's Σ h A, lattice units
    # The ksom law (issue 14; controller_cpp/README.md, bench/RESULTS.md). All
    # off (continuous: false, null_gain: 0, integral_gain: 0, delay_compensation:
    # false) is the paper-literal law, also selected by `controller --ksom-paper`
    # (`rig run --ksom-paper`). Only the map, the features and the measured
    # joints enter the law; no model Jacobian, no per-step pseudo-inverse.
    servo:
      # s⁻¹, held by the delay compensation below. make run, 2026-12-16, line / ellipse: 0.35 / 0.39 mm at 6,
      # 0.67 / 0.52 mm at 3 (K_i 9 as below: underdamped at kp 3).
      kp: 6.0
      # Ā(u) blended over the k nearest nodes by |u − w_γ| (false: winner's ΣhA).
      continuous: true
      neighbours: 8              # k
      rho: 0.5                   # kernel width, × the median spacing of lattice-neighbour centres
      # K_n, s⁻¹: pull towards the coarse move θ_map(u) in the map's null space (0: off; needs ARM_STATUS).
      # make run, 2026-12-16: line / ellipse 0.35 / 0.39 mm with it, 0.66 / 0.68 mm without.
      null_gain: 3.0
      null_rank: 3               # rank of Ā_γ whose complement is the null space (LJ has rank 3)
      null_corrections: 2        # leak corrections of the blended projector (0: plain blend)
      # K_i, s⁻²: integral of the image error (0: off), 9 = kp²/4: the PI loop's poles critically damped at
      # -3 s⁻¹ (s² + kp s + K_i). Measured in the rig (make run, 2026-12-16): line / ellipse 0.63 / 0.78 mm
      # at 1, 0.49 / 0.56 at 3, 0.35 / 0.39 at 9 (the map's inverse error leaves a velocity-proportional
      # lag that the integral takes up in ~kp/K_i s) ...
      integral_gain: 9.0
      integral_leak_s: 10        # ... leaking with this time constant (0: no leak) ...
      integral_limit: 2          # ... and clamped to ± this, px·s (× K_i: at most 18 px/s, the tasks' image speed)
      # Predict the ~40 ms old features to the time of the latest ARM_STATUS: the tip by Ḡ(θ − θ_image)
      # (Ḡ, the map's own Ā⁺; θ_image from the ARM_STATUS history), the target by its fed-forward velocity.
      delay_compensation: true
      # Gates, px/s: the pull in proportion to min(1, |u̇_t + Kp e| / this), the integral to
      # min(1, |u̇_t| / this) (0: always on; u̇_t is zero without feed-forward). Always on, they
      # left positioning at 0.1-0.3 px after 10 s (a slow mode: the PI pole near -K_i/Kp and the
      # pull's leak through the map's inexact null space); gated, 0.015 px.
      motion_gate_px_s: 2.0
      # px, > 0: at a still target the pull fades with the error instead, full at |e| = this (the gate
      # becomes min(1, |u̇_t| / motion_gate_px_s + |e| / this)); 0: the gate above, full from
      # motion_gate_px_s / kp = 0.33 px on, where the pull's leak held min-norm seed 2 0.62 px off a still
      # target (kinematic study; 0.14 px at 1, tracking unchanged; 3 and 10 position better and track
      # worse). controller_cpp/README.md, "Motion gates"; controller_cpp/bench/RESULTS.md.
      pull_full_error_px: 1.0
      # px, > 0: far from the target the joints move to the map's coarse move for it, θ̇ = kp (θ_map(u_t) − θ)
      # (seed 1's Eq. 28), all of it from this error on, blended into the visual law down to half of it;
      # 0: off. Kinematic study, 5 seeds: no approach from home lost (before: min-norm line worst 980 mm,
      # rpos3 252 px; weighted line 286 mm), min-norm line median 1.10 -> 0.76 mm (0.47 at 80 px, but at
      # 80 the rig's seed-3 line went 0.33-0.34 -> 0.35-0.38 mm; at 160 it stays 0.33).
      coarse_approach_px: 160
    # On-line refinement of the servo map while servoing (`controller --learn FILE`,
    # `rig run --learn FILE`; off otherwise): seed 1's Eq. (27) step with measured
    # pairs — Δu of the tip features between two images, Δθ of the joints at those
    # images' times (ARM_STATUS), its null-space part removed.
    learn:
      rate: 0.25                 # η in (0, 1): fraction of the residual removed per update
      min_du_px: 2.0             # pairs with |Δu| below this are not learnt from (tracker noise ≈ 0.03 px)
      max_change: 0.2            # per update, a node's Ā changes by at most this fraction (Frobenius)
      min_eigenvalue: 0.2        # refused if a node's task eigenvalues (its Ḡ × new Ā) fall below this
      max_span_s: 0.5            # a pair spans at most this long; else it starts again
    training:
      patterns: 500000
      seed: 3                    # judged over seeds 1-6, see controller_cpp/README.md
      theta_init: home           # θ_γ start at the rig's home pose + N(0, theta_noise²)
      theta_noise: 0.1           # rad
      a_noise: 0.003             # rad/px, A_γ start ~ N(0, a_noise²)
      margin_px: 2               # targets at least this far inside both images
      epsilon: [1.0, 0.05]       # exponential decay from initial to final over the run
      epsilon_prime: [0.9, 0.045]
      sigma: [2.5, 0.1]
      sigma_prime: [2.5, 0.1]
      h_cutoff: 1.0e-3           # neighbourhood members with h, h' below this are skipped
      min_dv_px: 1.0e-3          # no A update when |Δv| is below this
      clamp_nodes: false         # true: keep θ_γ inside the joint limits (fewer collapses, worse tracking)
      max_correction_rad: 0      # > 0: trust bound on the linear correction in the θ_γ update
      # After the paper's 500k patterns (ksom_train --no-polish: the paper's map alone, as the
      # paper-literal column uses): first θ_γ smoothed along the arm's self-motion, each sweep
      # moving every node half way towards its lattice neighbours' mean in the null space of its
      # observed image Jacobian, back onto its own features, inside the joint limits by
      # polish_limit_margin_rad; then A_γ of every node from exploratory moves of each joint in
      # turn at θ_γ (±2 mrad, the features observed), its rank-3 pseudo-inverse. Kinematic study,
      # configured law, seeds 1-5, median / worst (2026-12-25): min-norm line 0.76 / 8.46 mm
      # trained alone, 0.15 / 1.23 with A_γ only, 0.14 / 0.16 with both; controller_cpp/bench/RESULTS.md.
      polish: true
      polish_null_sweeps: 60
      polish_limit_margin_rad: 0.1 # the bridge stops a joint 5° (0.087 rad) inside its limit
      snapshot_every: 200        # patterns between Fig. 3 eigenvalue snapshots (--snapshots)
  ibvs:
    weights: [1, 1, 1, 1, 1, 1]  # W for the weighted pseudo-inverse
    relinearize_px: 1.0          # ibvs-local: (LJ)⁺ recomputed when the target moves by more than this

vertical2:
  law: pd-rbf                    # pd-rbf | pd
  # Set point before the first TARGET message (seed 2's start), centred px.
  default_target_px: [80, 15]
  # Features older than this relative to ARM_STATUS, or invalid: hold (see README).
  stale_after_s: 0.1
  hold_decay_s: 0.5              # the P term on the last valid error decays with this time constant
  max_dt_s: 0.01                 # longest step used to integrate Ŵ (gaps beyond are clipped)
  torque_limit_fraction: 1.0     # of max_current · torque_constant (config/rigs)
  pd_rbf:                        # seed 2 Section 4
    kp: [0.2, 0.2]
    kd: [0.3, 0.3]
    kw: 1.3
    kappa: 1.0e-4
    mu: 0.035
    estimated_lengths: [0.105, 0.105]   # m (true 0.21)
    rbf_neurons: 8
    rbf_first_centre: [100, 60]          # px, centres evenly spaced to the last
    rbf_last_centre: [-100, -60]
    rbf_widths: [30, 20]                 # p, px
