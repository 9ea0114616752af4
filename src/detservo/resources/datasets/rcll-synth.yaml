# Config of `detservo data synth` (strict keys: a misspelt key is an error).
# Lengths in metres, angles in radians. Relative paths are relative to this file.
name: rcll-synth
spec: rcll.yaml                       # the dataset spec (class names and sizes)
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
  distance: [0.15, 1.5]               # horizontal camera-target distance, log-uniform
  bearing: 0.785                      # camera position off the face normal, +-45 deg
  height: [0.87, 1.02]                # camera centre above the floor (belt at 0.90)
  target_region: 0.7                  # target appears in the central 70 % of the image
  roll: 0.05
  relative_yaw: 0.785                 # optical axis off the inward face normal, +-45 deg
  level: false                        # true: optical axis horizontal (studies/configs/rcll-synth-level.yaml)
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
