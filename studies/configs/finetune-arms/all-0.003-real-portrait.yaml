# finetune.yaml arm: a portrait input of the frame's aspect, 320 wide and 427 tall (a 608 x 800
# frame scaled by 0.53 in both axes).
# (docs/TRAINING.md, "The general base, and real frames at their aspect")
model: ssdlite320_mobilenet_v3_large
weights: export/ssdlite-rcll.onnx   # relative to the working folder (the repository root)
train: all               # head only reached a third of all layers' val mAP@0.5 at equal images
other_classes: new_head  # a dataset of other classes gets a new class head
input_size: 427
input_width: 320
anchor_scales: [0.03, 0.5]  # the shipped model's anchors (a different range is refused)
epochs: 30
batch_size: 16
optimizer: {name: adamw, lr: 0.003, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-real.yaml   # relative to this file; real frames need no added noise
patience: 8
precision: fp32          # on a 2-core CPU fp32 trains faster than bf16 autocast (fast.yaml)
channels_last: true
workers: 2
seed: 0
val_every: 1
