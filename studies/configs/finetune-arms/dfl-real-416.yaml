# finetune-dfl.yaml arm: the shorter side at 416 instead of 288 (a median ball at 12 px instead of 8.5; docs/TRAINING.md, The general base, and real frames at their aspect)
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-general.onnx
train: all
other_classes: new_head
input_size: 416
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
