# Fine-tune the shipped fast tier (export/ssdlite-rcll.onnx: SSDlite 320, anchors
# 0.03-0.5, trained on RCLL renders) on a team's own images of other classes:
#   detservo train --data DIR --recipe training/finetune.yaml \
#     --weights export/ssdlite-rcll.onnx --out runs/NAME [--epochs N]
# The model's features and box regression are kept and a new class head is trained for
# the dataset's classes; every layer trains, at the from-scratch rate. Training from the
# .onnx file unfolds the BatchNorm statistics that export folded into the convolutions
# (docs/TRAINING.md, Weights). Chosen on real robot-camera images (docs/TRAINING.md,
# Fine-tuning the shipped model).
model: ssdlite320_mobilenet_v3_large
weights: export/ssdlite-rcll.onnx   # relative to the working folder (the repository root)
train: all               # head only reached a third of all layers' val mAP@0.5 at equal images
other_classes: new_head  # a dataset of other classes gets a new class head
input_size: 320          # the shipped model's input
anchor_scales: [0.03, 0.5]  # the shipped model's anchors (a different range is refused)
epochs: 30
batch_size: 16
# 0.003 over 0.001 and 0.00015: val mAP@0.5 0.146, 0.114, 0.017 after 2432 images seen
optimizer: {name: adamw, lr: 0.003, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-real.yaml   # relative to this file; real frames need no added noise
patience: 8
precision: fp32          # on a 2-core CPU fp32 trains faster than bf16 autocast (fast.yaml)
channels_last: true
workers: 2
seed: 0
val_every: 1
