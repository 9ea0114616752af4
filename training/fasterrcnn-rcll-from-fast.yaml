# Accurate tier, started from the fast tier's backbone (one CPU session's training).
# detservo train --data datasets/rcll-synth-v2 --recipe training/fasterrcnn-rcll-from-fast.yaml \
#   --weights export/ssdlite-rcll.onnx --out runs/fasterrcnn-rcll-from-fast
# The shipped SSDlite export gives its MobileNetV3 blocks 0-12 and the C4 block's
# expansion, depthwise and squeeze-excite layers (backbone_transfer.py); the halved
# tail, the FPN, the RPN and the box head start random.
model: fasterrcnn_mobilenet_v3_large_fpn
weights: none           # given on the command line: --weights export/ssdlite-rcll.onnx
train: all
input_size: 480          # shorter side; 640 x 480 frames keep their size
roi_samples: 128         # torchvision's 512: train step 0.40 against 1.01 images/s (perf, fp32)
epochs: 1
batch_size: 4
optimizer: {name: sgd, lr: 0.02, momentum: 0.9, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 6
precision: fp32          # at 128 RoIs bf16 autocast ran 0.47 images/s (perf)
channels_last: true
workers: 2
seed: 0
