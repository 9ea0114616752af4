# Config of `detservo data synth`: rcll-synth-level.yaml's level views of the robot's
# camera, drawn nearer (0.15-0.5 m, where the servo moves the base and fine-tunes the
# gripper) and with more workpieces as targets. For fine-tuning a model that already
# knows the wider views (training/ssdlite-rcll-stage10.yaml).
#   detservo data synth --config datasets/rcll-synth-close.yaml --out datasets/rcll-synth-close --n 4000 --seed 5
# Lengths in metres, angles in radians. Relative paths are relative to this file.
name: rcll-synth-close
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
