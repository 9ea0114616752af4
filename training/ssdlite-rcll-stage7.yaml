# Fast tier, stage 7: the stage-6 model trained 3 more epochs on new renders of the
# robot's views (the same config as stage 6's, seed 2: other scenes). Stage 6's val
# mAP peaked at its epoch 3 of 4 on its 2400 images, so: new images, not more epochs.
# detservo data synth --config datasets/rcll-synth-level.yaml --out datasets/rcll-synth-level-2 --n 4000 --seed 2
# detservo train --data datasets/rcll-synth-level-2 --recipe training/ssdlite-rcll-stage7.yaml \
#   --weights runs/ssdlite-rcll-stage6/weights/best.pt --out runs/ssdlite-rcll-stage7
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll-stage6/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 3
batch_size: 16
optimizer: {name: adamw, lr: 0.00015, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 7
val_every: 1
