# The paper's four augmentations (PBVS with an off-the-shelf detector, RCLL):
# each image rotated by a multiple of a quarter turn, crop and pad, hide-and-seek,
# and CutMix with random unlabelled images pasted in.
# Offline, `detservo data augment DIR --recipe training/augment-paper.yaml --copies 4`
# gives every training image once at each of the four rotations.
# Load: detservo.augment.build_pipeline("training/augment-paper.yaml", mean_rgb=...)
name: paper
description: rot90 + crop/pad (-15%..+25%) + hide-and-seek + CutMix, as in the paper

rotate90:
  quarter_turns: [0, 1, 2, 3]   # k * pi/2, uniform; cycled by --copies
  p: 1.0

crop_and_pad:
  percent: [-0.15, 0.25]        # per side, fraction of the image size; negative crops
  sample_independently: true
  fill: [0, 0, 0]
  p: 1.0

hide_and_seek:
  cell_sizes: [0, 16, 32, 44, 56]  # pixels at reference_size; 0 hides nothing
  reference_size: 224
  hide_prob: 0.5
  fill: dataset_mean
  min_visibility: null          # boxes stay: the object is still there, partly hidden
  p: 1.0

cutmix:
  folder: null                  # the paper pasted random COCO images; set a folder of
                                # unlabelled images here; null uses generated textures
  area_range: [0.05, 0.4]       # lambda ~ Beta(1, 1) clipped to this range
  beta: [1.0, 1.0]
  min_visibility: 0.3           # boxes less visible than this are dropped, others shrink
  avoid_boxes: false
  cache_size: 64
  p: 0.5

boxes:                          # applied after every step, to every box (touched or not)
  min_visibility: 0.3           # after a crop: fraction of the box still in the image
  min_area: 16.0                # px^2
  min_size: 2.0                 # px
