# finetune.yaml arm: all layers, AdamW 0.003, augment-real, at a 416 x 416 input (docs/TRAINING.md, Fine-tuning the shipped model)
model: ssdlite320_mobilenet_v3_large
weights: export/ssdlite-rcll.onnx
train: all
other_classes: new_head
input_size: 416
anchor_scales:
- 0.03
- 0.5
epochs: 8
batch_size: 16
optimizer:
  name: adamw
  lr: 0.003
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
