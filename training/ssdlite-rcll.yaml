# Fast tier: SSDlite 320 (MobileNetV3-Large), the counterpart of the paper's YOLOv4-tiny.
# detservo train --data datasets/rcll-synth --recipe training/ssdlite-rcll.yaml
model: ssdlite320_mobilenet_v3_large
weights: none           # coco | none | PATH. No model hub is reachable here; where one is, --weights coco is the paper's recipe
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
epochs: 30
batch_size: 16
optimizer: {name: sgd, lr: 0.04, momentum: 0.9, weight_decay: 4.0e-5}
schedule: {kind: cosine, warmup_iters: 200, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: auto          # bf16 autocast on a CPU with AMX, AMP on CUDA
channels_last: true
workers: 2
seed: 0
