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
roi_samples: 128         # 512 (torchvision's) costs 2.2x the step time on 2 cores
epochs: 1
batch_size: 4
optimizer: {name: sgd, lr: 0.02, momentum: 0.9, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: augment-synth.yaml   # relative to this file
patience: 6
precision: fp32          # at 128 RoIs fp32 ran 0.69-0.82 images/s, bf16 0.55
channels_last: true
workers: 2
seed: 0
