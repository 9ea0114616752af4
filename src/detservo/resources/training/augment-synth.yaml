# Augmentation for the synthetic RCLL renders (`detservo data synth`).
# The renders are clean: flat lighting, no sensor noise, no blur, exact colours. On
# top of the paper's geometry and occlusion steps this recipe adds the photometric
# variation a real camera brings, and pastes generated textures (no folder needed).
# Chosen by reasoning about the renderer, not by a training comparison; the occlusion and
# rotation probabilities are lowered for a CPU budget of about 25k images seen.
name: synth
description: paper geometry + lighter occlusion + camera-like photometric noise, for synthetic data

rotate90:
  quarter_turns: [0, 1, 2, 3]
  p: 0.5                        # the gripper camera is upright: half the images stay so

crop_and_pad:
  percent: [-0.15, 0.25]
  sample_independently: true
  fill: dataset_mean
  p: 0.8

hide_and_seek:
  cell_sizes: [0, 16, 32, 44, 56]
  reference_size: 224
  hide_prob: 0.5
  fill: dataset_mean
  min_visibility: 0.2           # a box whose object is (almost) all hidden would teach
                                # the detector to see objects in grey cells: drop it
  p: 0.3                        # renders have few natural occluders; hide some of the time

cutmix:
  folder: null                  # generated textures: the renders' backgrounds are plain
  area_range: [0.05, 0.3]
  beta: [1.0, 1.0]
  min_visibility: 0.4
  avoid_boxes: false
  cache_size: 64
  p: 0.3

photometric:
  brightness_contrast: {brightness_limit: 0.25, contrast_limit: 0.25, p: 0.7}
  hue_saturation: {hue_shift_limit: 8, sat_shift_limit: 30, val_shift_limit: 15, p: 0.5}
  blur: {sigma_range: [0.5, 1.5], p: 0.3}
  noise: {std_range: [0.01, 0.04], p: 0.3}

boxes:                          # applied after every step, to every box (touched or not)
  min_visibility: 0.3
  min_area: 16.0
  min_size: 2.0
