# finetune-fcos.yaml (training/) with the shorter side at 320 instead of 480 (320 x 421 on 608 x 800): the study's FCOS arm
model: fcos_mobilenet_v3_large_fpn
weights: export/fcos-rcll.onnx
train: all
other_classes: new_head
input_size: 320
ema: null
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
