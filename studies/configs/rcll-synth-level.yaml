# Config of `detservo data synth` (strict keys: a misspelt key is an error): the views of
# the reference robot's camera (src/detservo/resources/robots/robotino.yaml), which is
# mounted level on the gripper's x/y carriages at 0.9305 m (gripper origin 0.893 m + camera
# 0.0375 m above it) and looks at a machine face from its approach: level, at that height
# +-6 mm, nearer the face normal than the shipped rcll-synth.yaml's views. Everything else as
# in rcll-synth.yaml. Its test split measures a model on the robot's views; steps 6 and 7
# of the shipped model's lineage trained on it (seeds 1 and 2; export/ssdlite-rcll.json).
#   detservo data synth --config studies/configs/rcll-synth-level.yaml --out datasets/rcll-synth-level --n 3000 --seed 1
# Lengths in metres, angles in radians. Relative paths are relative to this file.
name: rcll-synth-level
spec: ../../src/detservo/resources/datasets/rcll.yaml        # the dataset spec (class names and sizes)
layouts:                              # shipped names (src/detservo/resources/worlds/) or YAML paths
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
  distance: [0.15, 1.2]               # horizontal camera-target distance, log-uniform
  bearing: 0.5                        # camera position off the face normal, +-29 deg
  height: [0.925, 0.936]              # the robot's camera centre, 0.9305 m, +-6 mm
  target_region: 0.7                  # target appears in the central 70 % of the columns
  roll: 0.02
  relative_yaw: 0.5                   # optical axis off the inward face normal, +-29 deg
  level: true                         # optical axis horizontal: the target's row follows
scene:
  targets: {workpiece: 0.45, conveyor: 0.35, slide: 0.2}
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
