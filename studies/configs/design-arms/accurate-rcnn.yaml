# Faster R-CNN with a MobileNetV3-Large FPN backbone, started from the shipped fast
# tier's backbone: the accurate tier FCOS is compared with (docs/RESULTS.md).
#   detservo data synth --out datasets/rcll-synth-v2 --n 5000 --seed 0
#   detservo train --data datasets/rcll-synth-v2 --recipe studies/configs/design-arms/accurate-rcnn.yaml \
#     --out runs/accurate-rcnn
# The SSDlite export gives its MobileNetV3 blocks 0-12 and the C4 block's expansion,
# depthwise and squeeze-excite layers (detservo.training.backbone_transfer); the halved
# tail, the FPN, the RPN and the box head start random. Where a model hub is reachable,
# --weights coco starts the whole detector from COCO weights instead (the paper's recipe).
model: fasterrcnn_mobilenet_v3_large_fpn
weights: export/ssdlite-rcll.onnx   # relative to the working folder (the repository root)
train: all
input_size: 480          # the shorter side: 640 x 480 frames keep their size
roi_samples: 128         # torchvision's 512: a train step runs at 0.40 against 1.01 images/s (fp32, 2 cores)
epochs: 1                # 78 minutes on 2 cores: test mAP@0.5 0.516, @0.75 0.249; more epochs on a faster machine (--epochs)
batch_size: 4
optimizer: {name: sgd, lr: 0.02, momentum: 0.9, weight_decay: 1.0e-4}
schedule: {kind: cosine, warmup_iters: 100, warmup_factor: 0.001, min_lr_factor: 0.01}
augment: ../../../training/augment-synth.yaml   # relative to this file
patience: 6
precision: fp32          # at 128 RoIs bf16 autocast trains at 0.47 images/s, fp32 at 1.01 (2 cores)
channels_last: true
workers: 2
seed: 0
