# Fine-tune the shipped fast tier (export/ssdlite-rcll.onnx: SSDlite 320, classes
# workpiece, conveyor, slide, anchors 0.03-0.5) on new data of the same classes:
#   detservo train --data DIR --recipe training/finetune.yaml \
#     --weights export/ssdlite-rcll.onnx --out runs/NAME
# These are the settings of the last step of the shipped model's lineage (the card's
# provenance), which trained it 3 epochs on renders of the robot's level views. Training
# from the .onnx file unfolds the BatchNorm statistics that export folded into the
# convolutions (docs/TRAINING.md, Weights). A dataset with other classes needs --train
# given explicitly (a new class head is trained). Reasons for the low rate: docs/TRAINING.md.
model: ssdlite320_mobilenet_v3_large
weights: export/ssdlite-rcll.onnx   # relative to the working folder (the repository root)
train: all               # head | head+neck | all
input_size: 320          # the shipped model's input
anchor_scales: [0.03, 0.5]  # the shipped model's anchors (a different range is refused)
epochs: 3
batch_size: 16
# A twentieth of the from-scratch rate: on 50-200 images of a new domain every layer
# trained at 0.003 loses the learnt features, at 0.0003 it keeps 93-94 % of the base
# model's mAP@0.5 there (studies/pretrain_finetune.py).
optimizer: {name: adamw, lr: 0.00015, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32          # on a 2-core CPU fp32 trains faster than bf16 autocast (fast.yaml)
channels_last: true
workers: 2
seed: 0
val_every: 1
