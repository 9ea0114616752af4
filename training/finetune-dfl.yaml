# Fine-tune the distribution-edge detector (the fast tier's anchor-free design, e.g. the
# general base export/candidates/dfl-general.onnx) on a team's own real frames:
#   detservo train --data DIR --recipe training/finetune-dfl.yaml \
#     --weights export/candidates/dfl-general.onnx --out runs/NAME [--epochs N]
# Frames keep their aspect (portrait stays portrait): the shorter side is scaled to
# input_size, the longer to at most 4/3 of it, padded to a multiple of 32. The input rule
# (docs/TRAINING.md, "The general base, and real frames at their aspect"): pick
# input_size so that the median box's sqrt(w h) after the resize is at least two finest
# strides (16 px); `detservo train` prints it at the start. Features and box regression
# are kept, a new class head is trained; every layer trains. Chosen on the RoboCup MSL frames (docs/RESULTS.md, Real images).
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-general.onnx   # relative to the working folder
train: all
other_classes: new_head
input_size: 288
epochs: 30
batch_size: 16
optimizer: {name: adamw, lr: 0.001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-real.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
