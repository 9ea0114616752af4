# Design arm (h): arm (g) with mosaic (four frames into one, p 0.5, off for the last
# epoch). Arm (g): the distribution-edge detector
# (detservo.training.dfl_detector: PAN neck of 64 channels, decoupled separable head shared
# over strides 8-32, DFL + GIoU + quality focal loss, task-aligned assignment) at 427 x 320;
# its backbone from the shipped model, neck and head random, for the arms' budget.
# docs/TRAINING.md, "Design comparison"
model: dfl_mobilenet_v3_large_pan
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
mosaic: {p: 0.5, off_epochs: 1}
