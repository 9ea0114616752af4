# Step 10 of the distribution-edge detector: step 9 (export/candidates/dfl-rcll-step9.onnx)
# trained on at 384 x 288 (the frame's 4:3, no padding to the stride-32 divisor; 0.475 G
# multiply-adds against 0.616 G at 426 x 320), 20,000 images of the Table 1 renders'
# train split, mosaic in the first three epochs. docs/TRAINING.md, "The distribution-edge
# detector".
#   detservo data synth --out datasets/rcll-synth-v2 --n 5000 --seed 0
#   detservo train --data datasets/rcll-synth-v2 --recipe studies/configs/design-arms/dfl-288.yaml --out runs/dfl-288
model: dfl_mobilenet_v3_large_pan
weights: export/candidates/dfl-rcll-step9.onnx
train: all
input_size: 288
epochs: 5
batch_size: 16
optimizer: {name: adamw, lr: 0.001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-upright.yaml
mosaic: {p: 0.5, off_epochs: 2}
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
