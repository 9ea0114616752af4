# finetune.yaml arm: all layers for 5 epochs at AdamW 0.001, from head-first's last weights (docs/TRAINING.md, Fine-tuning the shipped model)
model: ssdlite320_mobilenet_v3_large
weights: runs/msl-arm-head-first/weights/last.pt
train: all
other_classes: new_head
input_size: 320
anchor_scales:
- 0.03
- 0.5
epochs: 5
batch_size: 16
optimizer:
  name: adamw
  lr: 0.001
  weight_decay: 0.0001
schedule:
  kind: cosine
  warmup_iters: 50
  warmup_factor: 0.001
  min_lr_factor: 0.01
augment: ../../../training/augment-real.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
