# Fast tier, stage 14: the shipped model (stage 7) trained 3 epochs on the servo's own
# frames: what the gripper camera saw in simulated bench and Grasping Challenge attempts
# (oracle driving, every 8th rendered frame, uncompressed; attempt draws from seed 1000,
# the bench's are 0 and 1). Stages 8-12 learnt from random views and widened the close
# boxes in the servo's frames; this stage learns from those frames themselves.
# python training/experiments/servo_frames_dataset.py --out datasets/rcll-servo-frames --n 4000 --every 8
# detservo train --data datasets/rcll-servo-frames --recipe training/ssdlite-rcll-stage14.yaml \
#   --weights export/ssdlite-rcll.onnx --out runs/ssdlite-rcll-stage14
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights export/ssdlite-rcll.onnx
train: all               # head | head+neck | all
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
seed: 14
val_every: 1
