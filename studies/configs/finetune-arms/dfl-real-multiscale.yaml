# finetune-dfl.yaml arm: each step's shorter side drawn from 224, 256, ..., 352 (0.78-1.22 x the 288 input), validated and exported at 288 (docs/TRAINING.md, The general base, and real frames at their aspect)
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-general.onnx
train: all
other_classes: new_head
input_size: 288
multi_scale: [224, 352]
epochs: 30
batch_size: 16
optimizer: {name: adamw, lr: 0.001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-real.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
