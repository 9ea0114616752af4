# Accurate tier: Faster R-CNN with a MobileNetV3-Large FPN backbone.
# detservo train --data datasets/rcll-synth --recipe training/fasterrcnn-rcll.yaml
model: fasterrcnn_mobilenet_v3_large_fpn
weights: none           # no model hub is reachable here; where one is, --weights coco is the paper's recipe
train: all
input_size: 480          # shorter side; 640 x 480 frames keep their size
epochs: 20
batch_size: 4
optimizer: {name: sgd, lr: 0.02, momentum: 0.9, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 200, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 6
precision: auto
channels_last: true
workers: 2
seed: 0
