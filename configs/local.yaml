# The embedded default: the demo corpus that `make demo` generates, processed on this machine.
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
  catalog: {}
