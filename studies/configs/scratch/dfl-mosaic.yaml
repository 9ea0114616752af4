# Learning speed from random weights (docs/TRAINING.md, "From random weights"): the
# distribution-edge detector with mosaic (off for the last epoch), about 20 minutes on 2 cores.
#   detservo data synth --out datasets/scratch-train --n 2400 --seed 99
#   detservo train --data datasets/scratch-train --recipe studies/configs/scratch/dfl-mosaic.yaml --out runs/scratch-dfl-mosaic
model: dfl_mobilenet_v3_large_pan
weights: none
train: all
input_size: 320
epochs: 3
batch_size: 16
optimizer: {name: adamw, lr: 0.002, weight_decay: 0.01}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.05}
augment: ../../../training/augment-upright.yaml
mosaic: {p: 0.5, off_epochs: 1}
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 3
