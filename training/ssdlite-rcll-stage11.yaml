# Fast tier, stage 11: stage 10 with one change, the data: 3200 close renders of the
# robot's views in which 40 % of the workpieces are bare bases
# (datasets/rcll-synth-close-bare.yaml). From the stage-7 model (shipped), 3 epochs at
# lr 1e-4, as stage 10. In the servo's frames stage 7 draws the simulator's bare red
# base 20 % too tall and 1.2 % too wide (3.8 % at the base station's input), a capped one
# 7 % and 0.4 %; stage 10, close renders with the usual workpiece mix, widened the bare
# base to 3.8 %.
# detservo data synth --config datasets/rcll-synth-close-bare.yaml --out datasets/rcll-synth-close-bare --n 4000 --seed 6
# detservo train --data datasets/rcll-synth-close-bare --recipe training/ssdlite-rcll-stage11.yaml \
#   --weights runs/ssdlite-rcll-stage7/weights/best.pt --out runs/ssdlite-rcll-stage11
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
seed: 11
val_every: 1
