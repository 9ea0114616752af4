# Accurate tier on a CPU budget: the fast tier's network at 512 x 512 input, fine-tuned
# from the shipped fast-tier checkpoint. 2.56x the pixels: a 10 px box on the 640 x 480
# frame is 8 px at the input instead of 5, and the finest feature map has 32 x 32 cells
# instead of 20 x 20. Why not Faster R-CNN here: its train step runs at 0.6 images/s on
# this CPU (1.8 h per epoch), so from random weights it cannot be trained in a session
# (docs/TRAINING.md, "The accurate tier").
# detservo train --data datasets/rcll-synth --recipe training/ssdlite512-rcll.yaml \
#   --weights runs/ssdlite-rcll-stage3/weights/best.pt --out runs/ssdlite512-rcll
model: ssdlite320_mobilenet_v3_large   # torchvision's builder name; the input size below overrides its 320
weights: none           # given on the command line: the fast tier's best.pt (same shapes)
train: all
input_size: 512          # square; boxes map back to the frame by the stretch
anchor_scales: [0.03, 0.5]  # relative to the input, as in the fast tier: the same boxes on the frame
epochs: 2
batch_size: 16
optimizer: {name: adamw, lr: 0.001, weight_decay: 1.0e-4}   # two thirds of stage 2's: the weights are trained, the scale is new
schedule: {kind: cosine, warmup_iters: 50, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 8
precision: fp32
channels_last: true
workers: 2
seed: 0
val_every: 1
