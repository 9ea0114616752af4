# Fast tier, stage 10: the stage-7 model (shipped) trained 3 more epochs on 3200 close
# renders of the robot's views (datasets/rcll-synth-close.yaml: 0.15-0.5 m, 70 % of the
# targets workpieces), at stage 9's rate. In the servo's frames at 0.15-0.25 m stage 7's
# workpiece boxes are 1-4 % too wide (3.8 % at the base station's input), so its depths
# come out short; stage 9, more renders of the full 0.15-1.2 m range, made it worse.
# detservo data synth --config datasets/rcll-synth-close.yaml --out datasets/rcll-synth-close --n 4000 --seed 5
# detservo train --data datasets/rcll-synth-close --recipe training/ssdlite-rcll-stage10.yaml \
#   --weights runs/ssdlite-rcll-stage7/weights/best.pt --out runs/ssdlite-rcll-stage10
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
seed: 10
val_every: 1
