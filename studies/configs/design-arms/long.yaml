# The long run of what won the design arms: the shipped design with the CIoU loss and a
# moving average of the weights, fine-tuned from the shipped model on new aimed and
# level-view renders (docs/TRAINING.md, "Design comparison", gives the data's commands).
model: ssdlite320_mobilenet_v3_large
weights: export/ssdlite-rcll.onnx
train: all
input_size: 320
iou_loss: ciou
ema: {decay: 0.995, ramp_steps: 100}
anchor_scales: [0.03, 0.5]
epochs: 4
batch_size: 16
optimizer: {name: adamw, lr: 0.0005, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-upright.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 2
