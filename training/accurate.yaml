# Accurate tier: FCOS on SSDlite's MobileNetV3-Large (detservo.training.fcos_mobilenet):
# an anchor-free head on a stride-8 to stride-64 pyramid, the 640 x 480 frame at
# 427 x 320 (no squash), its backbone from the shipped fast tier, neck and head random.
#   detservo data synth --out datasets/long-aimed --n 4000 --seed 5
#   detservo data synth --config studies/configs/rcll-synth-level.yaml --out datasets/long-level --n 2000 --seed 6
#   detservo data merge datasets/long-aimed datasets/long-level --out datasets/long-pool
#   detservo train --data datasets/long-pool --recipe training/accurate.yaml --out runs/accurate
# The SSDlite export gives every backbone tensor (the same reduced tail and BatchNorm).
model: fcos_mobilenet_v3_large_fpn
weights: export/ssdlite-rcll.onnx   # relative to the working folder (the repository root)
train: all
input_size: 320          # the shorter side: 640 x 480 frames become 427 x 320
ema: {decay: 0.995, ramp_steps: 100}
epochs: 3                # 14,400 images, as the fast tier's step 8 saw
batch_size: 16
optimizer: {name: adamw, lr: 0.0005, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-upright.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
