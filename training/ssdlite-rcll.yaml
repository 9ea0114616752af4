# Fast tier: SSDlite 320 (MobileNetV3-Large), the counterpart of the paper's YOLOv4-tiny.
# detservo train --data datasets/rcll-synth --recipe training/ssdlite-rcll.yaml
model: ssdlite320_mobilenet_v3_large
weights: none           # coco | none | PATH. No model hub is reachable here; where one is, --weights coco is the paper's recipe
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # default boxes 10-230 px at 320 (torchvision: 0.2-0.95, 64 px and up; our objects are 10-20 px)
epochs: 6                # about 55 min on 2 cores at 7 images/s (4000 training images)
batch_size: 16
# AdamW: from random weights it learns far faster than SGD here. Overfitting 64 training
# images, no augmentation, 10 epochs: train-set mAP@0.5 0.022 with SGD lr 0.04,
# 0.33 with AdamW 1e-3, 0.55 with AdamW 3e-3 (docs/TRAINING.md).
optimizer: {name: adamw, lr: 0.003, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 200, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32          # measured in the training loop, 2 threads: fp32 5.3 images/s, bf16 3.6 (depthwise convs gain nothing from AMX)
channels_last: true
workers: 2
seed: 0
val_every: 3              # validation + precise BN costs about a minute
