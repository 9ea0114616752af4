# Fast tier, stage 6: the stage-5 model trained 4 more epochs on renders of the reference
# robot's own views (datasets/rcll-synth-level: a level camera at 0.9305 m, see its
# config). In the bench's frames stage 5 drew workpiece boxes 2-9 % too wide and 20-30 %
# too tall (training/experiments/depth_cue_study.py), and the servo's depth is the width.
# detservo data synth --config datasets/rcll-synth-level.yaml --out datasets/rcll-synth-level --n 3000 --seed 1
# detservo train --data datasets/rcll-synth-level --recipe training/ssdlite-rcll-stage6.yaml \
#   --weights runs/ssdlite-rcll-stage5/weights/best.pt --out runs/ssdlite-rcll-stage6
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll-stage5/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 4
batch_size: 16
optimizer: {name: adamw, lr: 0.0002, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 6
val_every: 1
