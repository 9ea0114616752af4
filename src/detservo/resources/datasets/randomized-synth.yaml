# Config of `detservo data synth --config randomized-synth`: the RCLL world of rcll-synth.yaml
# randomized (domain randomization): generic labelled shapes, unlabelled clutter, random
# textures on every surface, random lights, backgrounds, frames, lenses and views
# (detservo.scene.randomized). Strict keys: a misspelt key is an error. Lengths in metres,
# angles in radians. Relative paths are relative to this file.
name: randomized-synth
spec: randomized.yaml                 # RCLL classes, then ball, box, cylinder, post, person
layouts:
  - paper-evaluation
  - grasping-challenge
splits: {train: 0.8, val: 0.1, test: 0.1}
min_visibility: 0.25
jpeg_quality: 92
view:                                 # the aimed views (randomize.camera adds free views)
  distance: [0.15, 3.0]
  bearing: 1.0
  height: [0.4, 1.5]
  target_region: 0.85
  roll: 0.25
  relative_yaw: 1.0
scene:
  targets: {workpiece: 0.45, conveyor: 0.35, slide: 0.2}
  extra_machines: [0, 3]
  workpiece_probability: 0.5
  floor_workpieces: [0, 3]
  distractors: [0, 0]                 # plain boxes and cylinders would be unlabelled look-alikes
  robots: [0, 0]                      # a robot's base is an unlabelled cylinder
  colour_variation: 0.3
effects:                              # wider than rcll-synth.yaml's
  exposure: [0.45, 1.8]
  white_balance: 0.2
  blur_probability: 0.5
  blur_sigma: [0.4, 2.2]
  noise_sigma: [0.0, 12.0]
  jpeg_probability: 0.4
  jpeg_quality: [30, 90]
randomize:
  camera:
    frames: [[640, 480], [480, 640], [800, 608], [608, 800], [320, 240]]   # width, height
    fov: [0.9, 1.6]                   # across the longer side (52-92 deg)
    principal_offset: 0.03
    distortion_probability: 0.5
    k1: [-0.3, 0.1]
    k2: [-0.05, 0.08]
    free_view_probability: 0.35       # a random pose in the field instead of an aimed view
    height: [0.2, 1.8]
    tilt: [-0.9, 0.2]
    roll: 0.35
  shapes:
    count: [2, 7]
    classes: {ball: 1.0, box: 1.0, cylinder: 1.0, post: 0.7, person: 0.5}
    ball_radius: [0.03, 0.25]
    box_size: [0.05, 0.6]
    cylinder_radius: [0.04, 0.25]     # wider than the machines' unlabelled stock cylinders
    cylinder_height: [0.08, 0.8]
    lying_probability: 0.3
    post_radius: [0.015, 0.06]
    post_height: [1.0, 2.2]           # taller than the unlabelled table legs (<= 0.95)
    person_radius: [0.17, 0.28]
    person_height: [1.5, 1.95]
    on_table_probability: 0.3
    placement_distance: [0.6, 7.0]       # horizontal, from the camera (shapes and clutter)
  distractors:                        # never labelled: tilted lumps, tables, panels, rugs
    count: [2, 8]
    kinds: {cluster: 1.0, table: 0.6, panel: 0.6, rug: 0.4}
    size: [0.05, 0.5]
    tables: [0, 2]
  textures:
    probability: 0.85                 # a primitive gets a random surface, else keeps its colour
    kinds: {flat: 1.0, checker: 0.6, stripes: 0.6, noise: 1.0, photo: 1.0}
    scale: [0.01, 0.6]                # pattern cell, log-uniform
    # folder: /path/to/photos         # optional: photos (jpg, png, ...) for "photo" surfaces
  lights:
    count: [1, 4]
    elevation: [0.15, 1.5]
    intensity: [0.2, 0.9]
    tint: 0.35
    ambient: [0.1, 0.6]
  background:
    kinds: {photo: 1.0, surface: 1.0, backdrop: 1.0}   # photo needs textures.folder
