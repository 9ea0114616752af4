# Design arm (d) trained as long as the SSDlite step 8 (long.yaml): FCOS on the SSDlite
# backbone (detservo.training.fcos_mobilenet), 427 x 320 input, its backbone from the
# shipped model, neck and head random, a moving average of the weights; the same data,
# images seen (3 epochs of 4,800) and optimiser as long.yaml's run
# (docs/TRAINING.md, "Design comparison").
model: fcos_mobilenet_v3_large_fpn
weights: export/ssdlite-rcll.onnx
train: all
input_size: 320
ema: {decay: 0.995, ramp_steps: 100}
epochs: 3
batch_size: 16
optimizer: {name: adamw, lr: 0.0005, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-upright.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
