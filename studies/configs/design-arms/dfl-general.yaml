# The general base: step 10 of the distribution-edge detector
# (export/candidates/dfl-rcll-step10.onnx) trained on for two epochs of randomized-world
# renders (domain randomization: random textures, lights, backgrounds, clutter, lenses,
# portrait and landscape frames; the RCLL classes plus ball, box, cylinder, post and person)
# pooled with the Table 1 renders' train split, at half step 10's rate, no mosaic. The RCLL
# classes keep their score rows (the pool's classes include step 10's); the generic
# classes start at the prior. docs/TRAINING.md, "The general base".
#   detservo data synth --config randomized-synth --out datasets/randomized --n 3000 --seed 0
#   detservo data merge datasets/randomized datasets/rcll-synth-v2 --out datasets/general
#   detservo train --data datasets/general --recipe studies/configs/design-arms/dfl-general.yaml --out runs/dfl-general
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-rcll-step10.onnx
train: all
other_classes: new_head
input_size: 288
epochs: 2
batch_size: 16
optimizer: {name: adamw, lr: 0.0005, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-upright.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
