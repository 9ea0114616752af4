# The accurate tier's design (FCOS, export/fcos-rcll.onnx) fine-tuned on real frames as
# finetune-dfl.yaml does the fast tier's: frames keep their aspect (shorter side at
# input_size, longer at most 4/3 of it), features and box regression kept, a new class
# head, every layer trains (docs/RESULTS.md, Real images).
model: fcos_mobilenet_v3_large_fpn
weights: export/fcos-rcll.onnx
train: all
other_classes: new_head
input_size: 320
ema: null
epochs: 30
batch_size: 16
optimizer: {name: adamw, lr: 0.001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-real.yaml
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
