# A shifted domain for the pretrain / fine-tune experiment (studies/pretrain_finetune.py):
# another camera (wider lens, other principal point), darker and warmer lighting, stronger colour
# variation and sensor noise. Same classes and physical sizes as the shipped rcll.yaml.
name: rcll-shifted
spec: ../../src/detservo/resources/datasets/rcll.yaml
layouts: [paper-evaluation, grasping-challenge]
splits: {train: 0.8, val: 0.1, test: 0.1}
min_visibility: 0.25
jpeg_quality: 85
camera: {width: 640, height: 480, fx: 470.0, fy: 470.0, cx: 330.0, cy: 248.0, dist: [0.0, 0.0, 0.0, 0.0, 0.0]}
scene:
  colour_variation: 0.35
  ambient: [0.12, 0.3]
  background_probability: 0.6
effects:
  exposure: [0.45, 0.9]
  white_balance: 0.25
  blur_probability: 0.6
  blur_sigma: [0.6, 1.8]
  noise_sigma: [3.0, 10.0]
  jpeg_probability: 0.6
  jpeg_quality: [30, 70]
