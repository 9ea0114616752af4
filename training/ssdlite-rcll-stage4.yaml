# Fast tier, stage 4: fine-tune the stage-3 model for 3 epochs on the world whose slide
# end is drawn visibly (a dark end stop; docs/TRAINING.md). A third of stage 2's rate:
# the workpiece and conveyor features are learnt and only the slide must change, and a
# warm restart at 0.0015 cost 0.06 val mAP@0.5 for its first 2-4 epochs (stage 3).
# detservo train --data datasets/rcll-synth-v2 --recipe training/ssdlite-rcll-stage4.yaml \
#   --weights runs/ssdlite-rcll-stage3/weights/best.pt --out runs/ssdlite-rcll-stage4
model: ssdlite320_mobilenet_v3_large
weights: none           # given on the command line: --weights runs/ssdlite-rcll-stage3/weights/best.pt
train: all               # head | head+neck | all
input_size: 320          # fixed square input of SSDlite 320
anchor_scales: [0.03, 0.5]  # as in stage 1 (default boxes 10-230 px at 320)
epochs: 3                # about 60 minutes here at 4 images/s
batch_size: 16
optimizer: {name: adamw, lr: 0.0005, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
