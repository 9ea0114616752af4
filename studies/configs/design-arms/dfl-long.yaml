# Step 9 of the distribution-edge detector (export/candidates/dfl-rcll-step8.onnx, design
# arm (g)) trained on: 8,000 images of the Table 1 renders' train split, mosaic in the
# first epoch. docs/TRAINING.md, "The distribution-edge detector".
#   detservo data synth --out datasets/rcll-synth-v2 --n 5000 --seed 0
#   detservo train --data datasets/rcll-synth-v2 --recipe studies/configs/design-arms/dfl-long.yaml --out runs/dfl-long
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-rcll-step8.onnx
train: all
input_size: 320
epochs: 2
batch_size: 16
optimizer: {name: adamw, lr: 0.001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-upright.yaml
mosaic: {p: 0.5, off_epochs: 1}
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 2
