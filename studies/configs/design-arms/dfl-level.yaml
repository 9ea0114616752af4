# Step 11 of the distribution-edge detector: step 10 (export/candidates/dfl-rcll-step10.onnx)
# trained on for one epoch of the Table 1 renders' train split pooled with renders of the
# robot's level camera views (the views the default's steps 6 and 7 trained on), at half
# step 10's rate, no mosaic. docs/TRAINING.md, "The distribution-edge detector".
#   detservo data synth --config studies/configs/rcll-synth-level.yaml --out datasets/rcll-synth-level --n 3000 --seed 1
#   detservo data merge datasets/rcll-synth-v2 datasets/rcll-synth-level --out datasets/v2-level
#   detservo train --data datasets/v2-level --recipe studies/configs/design-arms/dfl-level.yaml --out runs/dfl-level
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-rcll-step10.onnx
train: all
input_size: 288
epochs: 1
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
