# Accurate tier, second stage: the stage-one FCOS (training/accurate.yaml) trained on at
# the camera's native 640 x 480, where a 16 px box holds a 2 x 2 block of stride-8 points
# (at 427 x 320 most boxes under 16 px hold none, and FCOS never assigns them).
#   detservo train --data datasets/long-pool --recipe training/accurate-native.yaml --out runs/accurate-native
model: fcos_mobilenet_v3_large_fpn
weights: runs/accurate/weights/last.pt   # stage one's checkpoint (its EMA weights)
train: all
input_size: 480          # the shorter side: 640 x 480 frames are not resized
ema: {decay: 0.995, ramp_steps: 100}
epochs: 3                # 14,400 images more
batch_size: 16
optimizer: {name: adamw, lr: 0.0002, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.01, min_lr_factor: 0.01}
augment: augment-upright.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 1
val_every: 1
