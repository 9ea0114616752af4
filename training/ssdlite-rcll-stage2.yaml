# Fast tier, stage 2: continue the stage-1 model (training/ssdlite-rcll.yaml) for 10 more
# epochs with a fresh cosine from half the learning rate (warm restart).
# detservo train --data datasets/rcll-synth --recipe training/ssdlite-rcll-stage2.yaml \
#   --weights runs/ssdlite-rcll/weights/best.pt --out runs/ssdlite-rcll-stage2
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # default boxes 10-230 px at 320 (torchvision: 0.2-0.95, 64 px and up; our objects are 10-20 px)
epochs: 10               # about 95 min on 2 cores at 7 images/s
batch_size: 16
# AdamW: from random weights it learns far faster than SGD here. Overfitting 64 training
# images, no augmentation, 10 epochs: train-set mAP@0.5 0.022 with SGD lr 0.04,
# 0.33 with AdamW 1e-3, 0.55 with AdamW 3e-3 (docs/TRAINING.md).
optimizer: {name: adamw, lr: 0.0015, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32          # measured in the training loop, 2 threads: fp32 5.3 images/s, bf16 3.6 (depthwise convs gain nothing from AMX)
channels_last: true
workers: 2
seed: 0
val_every: 2
