# Fast tier, stage 12: stage 11 with the views narrowed to the servo's fine-tune pose
# (datasets/rcll-synth-straight.yaml: straight on within +-3 deg, 0.15-0.35 m, 40 % bare
# bases). From the stage-7 model (shipped), 3 epochs at lr 1e-4, as stages 10 and 11,
# which widened the close belt boxes in the servo's frames (1.2 % -> 3.7-3.8 %); from
# aside, as their renders saw it, a rail often hides one side of a belt workpiece.
# detservo data synth --config datasets/rcll-synth-straight.yaml --out datasets/rcll-synth-straight --n 4000 --seed 7
# detservo train --data datasets/rcll-synth-straight --recipe training/ssdlite-rcll-stage12.yaml \
#   --weights runs/ssdlite-rcll-stage7/weights/best.pt --out runs/ssdlite-rcll-stage12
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
seed: 12
val_every: 1
