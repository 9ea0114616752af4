# Fast tier, stage 5: the stage-4 model trained 5 more epochs on the same renders
# (datasets/rcll-synth-v2). Stage 4's validation mAP@0.5 still rose at its last epoch
# (0.637, 0.678, 0.681) and close-range box accuracy is what fails the bench
# (docs/RESULTS.md), so: more epochs, a warm restart at 0.6 x stage 4's rate.
# detservo train --data datasets/rcll-synth-v2 --recipe training/ssdlite-rcll-stage5.yaml \
#   --weights runs/ssdlite-rcll-stage4/weights/best.pt --out runs/ssdlite-rcll-stage5
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll-stage4/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 5                # 57.5 minutes here (5.7-7.4 images/s)
batch_size: 16
optimizer: {name: adamw, lr: 0.0003, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 5                  # not stage 4's 0: new augmentation draws
val_every: 1
