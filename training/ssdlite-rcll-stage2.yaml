# Fast tier, stage 2: continue the stage-1 model (training/ssdlite-rcll.yaml) for 10 more
# epochs with a fresh cosine from half the learning rate (warm restart).
# detservo train --data datasets/rcll-synth --recipe training/ssdlite-rcll-stage2.yaml \
#   --weights runs/ssdlite-rcll/weights/best.pt --out runs/ssdlite-rcll-stage2
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # default boxes 10-230 px at 320 (torchvision: 0.2-0.95, 64 px and up; our objects are 10-20 px)
epochs: 10               # 8 epochs took 101 min here (docs/TRAINING.md)
batch_size: 16
# Every other key as in stage 1 (reasons there and in docs/TRAINING.md); the rate is half
# of stage 1's, the warm-up shorter, validation more frequent.
optimizer: {name: adamw, lr: 0.0015, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32          # measured in the training loop, 2 threads: fp32 5.3 images/s, bf16 3.6 (depthwise convs gain nothing from AMX)
channels_last: true
workers: 2
seed: 0
val_every: 2
