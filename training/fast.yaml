# Fast tier from scratch: SSDlite 320 (MobileNetV3-Large), the counterpart of the paper's
# YOLOv4-tiny, and the model the robot runs.
#   detservo data synth --out datasets/rcll-synth --n 5000 --seed 0
#   detservo train --data datasets/rcll-synth --recipe training/fast.yaml --out runs/fast
# Where a model hub is reachable, --weights coco starts from COCO weights (the paper's
# recipe); none trains from random weights. Reasons for each setting: docs/TRAINING.md.
model: ssdlite320_mobilenet_v3_large
weights: none           # coco | none | a checkpoint (.pt) | an fp32 SSDlite or FCOS export (.onnx)
train: all               # head | head+neck | all
input_size: 320          # the fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # default boxes 10-230 px at 320; torchvision's 0.2-0.95 starts at 64 px, the RCLL boxes are 10-20 px
epochs: 6                # 24,000 images seen on 4000 renders: val mAP@0.5 0.317, still rising
batch_size: 16
# AdamW: from random weights SGD does not learn on these renders (overfitting 64 images:
# train-set mAP@0.5 0.022 with SGD lr 0.04, 0.33 with AdamW 1e-3, 0.55 with AdamW 3e-3).
optimizer: {name: adamw, lr: 0.003, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 200, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8              # validations without a better val mAP@0.5 before the run stops
precision: fp32          # on a 2-core CPU fp32 trains at 5.3 images/s, bf16 autocast at 3.6
channels_last: true
workers: 2
seed: 0
val_every: 3             # validation and the BatchNorm re-estimation cost about a minute on 2 cores
