# Fine-tune the accurate tier's design (FCOS, export/fcos-rcll.onnx) on a team's own real
# frames, for the best boxes at about a quarter of the fast design's frame rate:
#   detservo train --data DIR --recipe training/finetune-fcos.yaml --out runs/NAME
# Frames keep their aspect as in finetune-dfl.yaml (shorter side input_size, longer at
# most 4/3 of it, padded to a multiple of 32): 480 x 631 on 608 x 800, the accurate tier's
# own scale; the input rule's line is printed at the start. Features and box regression
# are kept, a new class head is trained; every layer trains. FCOS scores run lower than
# SSD's: export with --score-threshold at the best-F1 score that `detservo eval --split
# val` prints. Chosen on the RoboCup MSL frames over shorter side 320 (docs/RESULTS.md,
# Real images).
model: fcos_mobilenet_v3_large_fpn
weights: export/fcos-rcll.onnx   # relative to the working folder
train: all
other_classes: new_head
input_size: 480
ema: null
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
