# Config of `detservo data synth`: rcll-synth-close-bare.yaml's views narrowed to the
# servo's fine-tune pose: straight on to the face (bearing and yaw within +-3 deg), at
# 0.15-0.35 m, the target near the image centre, so that a belt workpiece stands between
# its rails as the robot sees it before a grasp (from aside, a rail hides one side of it).
# For training/ssdlite-rcll-stage12.yaml.
#   detservo data synth --config datasets/rcll-synth-straight.yaml --out datasets/rcll-synth-straight --n 4000 --seed 7
name: rcll-synth-straight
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
  distance: [0.15, 0.35]              # horizontal camera-target distance, log-uniform
  bearing: 0.05                       # camera position off the face normal, +-3 deg
  height: [0.925, 0.936]              # the robot's camera centre, 0.9305 m, +-6 mm
  target_region: 0.3                  # target in the central 30 % of the columns
  roll: 0.02
  relative_yaw: 0.05                  # optical axis off the inward face normal, +-3 deg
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
