# Design arm (d''): FCOS with separable towers (detservo.training.fcos_mobilenet,
# fcoslite) at the frame's 4:3, 426 x 320 (no squash), exported as points-raw; its
# backbone from the shipped model, neck and head random, for the arms' budget.
# docs/TRAINING.md, "Design comparison"
model: fcoslite_mobilenet_v3_large_fpn
weights: export/ssdlite-rcll.onnx
train: all
input_size: 320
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
