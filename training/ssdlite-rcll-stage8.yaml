# Fast tier, stage 8: the stage-7 model trained 3 more epochs on new renders of the
# robot's views (the same config, seed 3: other scenes). Stage 7's val mAP still rose
# at its last epoch (0.787 -> 0.791, @0.75 0.505 -> 0.540). Measured, not shipped: val
# 0.777/0.493, 0.783/0.504 (best), 0.782/0.512; test about stage 7's, but the bench
# 78/100 against stage 7's 90 (docs/RESULTS.md).
# detservo data synth --config datasets/rcll-synth-level.yaml --out datasets/rcll-synth-level-3 --n 4000 --seed 3
# detservo train --data datasets/rcll-synth-level-3 --recipe training/ssdlite-rcll-stage8.yaml \
#   --weights runs/ssdlite-rcll-stage7/weights/best.pt --out runs/ssdlite-rcll-stage8
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll-stage7/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 3
batch_size: 16
optimizer: {name: adamw, lr: 0.0001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 8
val_every: 1
