# Design arm (c), an IoU box loss: complete IoU beside smooth L1, fine-tuned from the shipped model for the arms' budget.
# docs/TRAINING.md, "Design comparison"
model: ssdlite320_mobilenet_v3_large
weights: export/ssdlite-rcll.onnx
train: all
input_size: 320
iou_loss: ciou
anchor_scales: [0.03, 0.5]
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
