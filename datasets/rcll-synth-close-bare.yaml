# Config of `detservo data synth`: rcll-synth-close.yaml (the robot's level views at
# 0.15-0.5 m, 70 % workpiece targets) with 40 % of the workpieces bare bases, no ring and
# no cap, as the base station hands them out and as the simulator's picks are. The other
# configs draw a bare base for 1 in 10 workpieces (no ring 1/4, no cap 0.4), and in the
# servo's frames a model trained on them draws a bare base's box 20 % too tall and 1 %
# too wide at 0.15-0.25 m (a capped one with a ring: 7 % and 0.4 %; docs/RESULTS.md).
# For training/ssdlite-rcll-stage11.yaml.
#   detservo data synth --config datasets/rcll-synth-close-bare.yaml --out datasets/rcll-synth-close-bare --n 4000 --seed 6
# Lengths in metres, angles in radians. Relative paths are relative to this file.
name: rcll-synth-close-bare
spec: rcll.yaml                       # the dataset spec (class names and sizes)
layouts:                              # shipped names or YAML paths (servo/worlds/)
  - paper-evaluation
  - grasping-challenge
splits: {train: 0.8, val: 0.1, test: 0.1}
min_visibility: 0.25                  # objects less visible than this get no label
jpeg_quality: 92
camera:                               # the paper-era gripper camera
  width: 640
  height: 480
  fx: 618.43
  fy: 618.43
  cx: 312.16
  cy: 235.06
  dist: [0.0, 0.0, 0.0, 0.0, 0.0]     # k1, k2, p1, p2, k3
view:
  distance: [0.15, 0.5]               # horizontal camera-target distance, log-uniform
  bearing: 0.5                        # camera position off the face normal, +-29 deg
  height: [0.925, 0.936]              # the robot's camera centre, 0.9305 m, +-6 mm
  target_region: 0.7                  # target appears in the central 70 % of the columns
  roll: 0.02
  relative_yaw: 0.5                   # optical axis off the inward face normal, +-29 deg
  level: true                         # optical axis horizontal: the target's row follows
scene:
  targets: {workpiece: 0.7, conveyor: 0.2, slide: 0.1}
  extra_machines: [0, 3]
  workpiece_probability: 0.5          # per belt end, shelf slot
  bare_workpiece_probability: 0.4     # a bare base: no ring, no cap
  floor_workpieces: [0, 2]
  distractors: [1, 5]
  robots: [0, 2]
  colour_variation: 0.1
  background_probability: 0.9
  ambient: [0.3, 0.6]
effects:
  exposure: [0.7, 1.35]
  white_balance: 0.08
  blur_probability: 0.4
  blur_sigma: [0.4, 1.4]
  noise_sigma: [0.0, 6.0]
  jpeg_probability: 0.3
  jpeg_quality: [40, 90]
