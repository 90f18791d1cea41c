# The embedded default: the synthetic corpus that `make demo` generates, processed on this machine
# with the `synthetic` estimator backends (ground truth plus realistic noise), then ComPose,
# anchoring, the robot checks and the exports, each stage with its defaults.
# Only what differs from a default is written here: `compose config explain [STAGE]` lists every
# parameter with its type, default and description.
# Relative paths are relative to this file's directory.
store: ../runs/local
corpus: ../data/demo/manifest.csv
stages:
  decode: {}
  mask: {backend: {name: synthetic}}      # ground-truth masks with segmenter-like errors
  pointmap: {backend: {name: synthetic}}  # ground-truth depth with reconstruction-like errors
  hands: {backend: {name: synthetic}}     # ground-truth joints with hand-estimator-like errors
  catalog: {}
  compose: {}        # the shipped cpu checkpoint
  anchor: {}         # evidence-gated re-anchoring every 6 frames, confidence, smoothing
  feasibility: {}    # Franka Panda: IK, retiming to its limits, OSC replay in robosuite
  robot_view: {}     # the Panda rendered along its retimed path
  mcap: {}
  report: {}
  lerobot: {}
