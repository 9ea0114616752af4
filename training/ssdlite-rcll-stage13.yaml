# Fast tier, stage 13: stage 11 again (the shipped model, 3 epochs on close renders with
# 40 % bare bases, lr 0.0001), with every BatchNorm's statistics frozen. Stages 8-12 each
# re-estimated BatchNorm on their training batches, and each widened the close boxes in
# the servo's frames; this stage tells whether the statistics or the weights do that.
# Stage 7's checkpoint is gone, so it starts from the shipped export itself: training
# from an .onnx file unfolds BatchNorm out of its convolutions (docs/TRAINING.md).
# detservo data synth --config datasets/rcll-synth-close-bare.yaml --out datasets/rcll-synth-close-bare --n 4000 --seed 6
# detservo train --data datasets/rcll-synth-close-bare --recipe training/ssdlite-rcll-stage13.yaml \
#   --weights export/ssdlite-rcll.onnx --out runs/ssdlite-rcll-stage13
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights export/ssdlite-rcll.onnx
train: all               # head | head+neck | all
batchnorm: frozen        # running statistics as unfolded from the export, never re-estimated
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 3
batch_size: 16
optimizer: {name: adamw, lr: 0.0001, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 11
val_every: 1
