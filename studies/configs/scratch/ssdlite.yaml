# Learning speed from random weights (docs/TRAINING.md, "From random weights"): today's fast
# tier (training/fast.yaml's settings), about 20 minutes on 2 cores.
#   detservo train --data datasets/scratch-train --recipe studies/configs/scratch/ssdlite.yaml --out runs/scratch-ssdlite
model: ssdlite320_mobilenet_v3_large
weights: none
train: all
input_size: 320
anchor_scales: [0.03, 0.5]
epochs: 6
batch_size: 16
optimizer: {name: adamw, lr: 0.003, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 200, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-synth.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 6
