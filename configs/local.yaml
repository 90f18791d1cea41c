# The embedded default: the synthetic corpus that `make demo` generates, processed on this machine
# with the `synthetic` estimator backends (ground truth plus realistic noise).
# Relative paths are relative to this file's directory.
store: ../runs/local
corpus: ../data/demo/manifest.csv
seed: 0
executor:
  kind: inprocess
stages:
  decode:
    max_frames: 300      # longer clips are subsampled uniformly to this many frames
    long_side: 640       # stored frames' longer side in pixels (0 keeps the source size)
    default_hfov_deg: 65 # horizontal field of view used when the manifest has no intrinsics
    jpeg_quality: 90
  mask:
    min_area_px: 100     # masks under this many pixels are dropped as noise
    backend: {name: synthetic, boundary_px: 2, flicker_probability: 0.05, miss_probability: 0.03}
  pointmap:
    max_points: 5000
    backend: {name: synthetic, depth_noise: 0.01, scale_range: [0.7, 1.4], hole_fraction: 0.05}
  hands:
    backend: {name: synthetic, joint_noise_m: 0.004, articulation_bias_m: 0.003, drop_probability: 0.03}
  catalog: {}
