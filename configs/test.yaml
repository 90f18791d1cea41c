# The held-out test of ComPose: a synthetic corpus with a seed (9) used neither in training nor in
# choosing between training configurations (configs/heldout.yaml, seed 7, served that).
#   compose synth --out data/test --videos 16 --seed 9
#   compose run configs/test.yaml
#   compose eval --pred configs/test.yaml --gt data/test
store: ../runs/test
corpus: ../data/test/manifest.csv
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
  compose: {checkpoint: null, window: 3}
  anchor: {every: 8, rotation_window: 5, translation_window: 5}
