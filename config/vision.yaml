# vision_proc settings per rig. LED colours come from the rig file (leds:);
# here only how the tracker finds them. Score levels are fractions of the lit
# LED's score above the local background (RGB8: the LED's chroma; GRAY8: the
# intensity, gray_level defaults to the colour's luminance).
defaults: &defaults
  coarse_step: 2            # px; ≤ the smallest LED radius in the image
  roi_margin: 3             # px around a candidate's coarse bounding box
  max_candidates: 32        # per LED and image; more = clutter, LED invalid
  separate_classes: true    # each LED's score is blind to the other LED's colour (R−B, G−B):
                            # the virtual target, added as light, never biases the end effector
  max_pair_dt_s: null       # null: half the camera frame period
  triangulate: true         # monitoring only (ee_xyz, target_xyz)
  led_defaults: &led_defaults
    seed_fraction: 0.5      # coarse pixel at/above starts a candidate blob
    low_fraction: 0.12      # weight 0 at/below: the noise floor
    high_fraction: 0.9      # weight 1 at/above
    min_area: 4.0           # px²: a 320x240 LED of 12 mm at 2.5 m is ~ 3-4 px radius
    max_area: 3000.0
    max_elongation: 1.5     # major/minor axis; a half-occluded disk is ~1.9
    min_fill: 0.6
  leds:
    end_effector: *led_defaults
    target: *led_defaults

powercube7: *defaults
vertical2: *defaults
