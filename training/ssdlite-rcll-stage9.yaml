# Fast tier, stage 9: the stage-7 model (the shipped one before this stage) trained 4
# more epochs on 6400 new renders of the robot's views (the same config, seed 4), twice
# stage 8's set: stage 8 (3 epochs on 3200, lr 1e-4) held val and test about level with
# stage 7, so this stage tries more scenes at the same rate.
# detservo data synth --config datasets/rcll-synth-level.yaml --out datasets/rcll-synth-level-4 --n 8000 --seed 4
# detservo train --data datasets/rcll-synth-level-4 --recipe training/ssdlite-rcll-stage9.yaml \
#   --weights runs/ssdlite-rcll-stage7/weights/best.pt --out runs/ssdlite-rcll-stage9
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll-stage7/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 4
batch_size: 16
optimizer: {name: adamw, lr: 0.0001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 9
val_every: 1
