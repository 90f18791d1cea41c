# The inputs ComPose is trained on: a synthetic corpus rendered with
#   compose synth --out data/train --videos 100 --seed 100
# through the same perception stages (synthetic backends) as configs/local.yaml.
store: ../runs/train-corpus
corpus: ../data/train/manifest.csv
seed: 0
executor:
  kind: inprocess
stages:
  decode: {max_frames: 300, long_side: 640, default_hfov_deg: 65, jpeg_quality: 90}
  mask:
    min_area_px: 100
    backend: {name: synthetic, boundary_px: 2, flicker_probability: 0.05, miss_probability: 0.03}
  pointmap:
    max_points: 5000
    backend: {name: synthetic, depth_noise: 0.01, scale_range: [0.7, 1.4], hole_fraction: 0.05}
  hands:
    backend: {name: synthetic, joint_noise_m: 0.004, articulation_bias_m: 0.003, drop_probability: 0.03}
