# Augmentation for a team's own camera images (training/finetune.yaml).
# Real frames already carry the camera's noise, blur and light, and the camera is
# upright on the robot, so this recipe keeps the frame's orientation (people and
# posts stay vertical) and adds a mirror, scale, position and occlusion variation
# and a little light.
name: real
description: mirror, crop and pad, light occlusion and light photometric variation; no rotation

hflip:
  p: 0.5                        # a field seen by a robot has no left or right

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
  min_visibility: 0.2
  p: 0.2

photometric:
  brightness_contrast: {brightness_limit: 0.2, contrast_limit: 0.2, p: 0.5}
  hue_saturation: {hue_shift_limit: 5, sat_shift_limit: 20, val_shift_limit: 10, p: 0.3}

boxes:
  min_visibility: 0.3
  min_area: 16.0
  min_size: 2.0
