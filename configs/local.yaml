# The embedded default: the synthetic corpus that `make demo` generates, processed on this machine
# with the `synthetic` estimator backends (ground truth plus realistic noise), then ComPose,
# anchoring, the robot checks and the exports.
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
  compose:
    checkpoint: null     # null: the shipped cpu checkpoint (workers/compose/checkpoints/cpu)
    window: 3            # frames per network window, sliding by one
    object_cue: {max_points: 1500}
  anchor:
    every: 6             # re-anchor every K frames (0: off, the paper's "w/o anchor"); K <= 6 keeps trained gaps
    gate: {enabled: true}  # apply each correction only as far as its evidence supports it (docs/method.md)
    confidence: {confident_deg: 6.0}  # predicted rotation error at which a frame's confidence is 0.5
    rotation_window: 5   # centred quaternion averaging
    translation_window: 5
  feasibility:
    start_point_m: [0.45, 0.0, 0.15]  # where the trajectory starts, Panda base frame
    max_extent_m: 0.35   # auto scale keeps the path within this distance of its start
    time_scale: 1.0      # the robot's fastest pace: the video's (retiming slows it where the Panda must)
    retime: true         # toppra, within the joint velocity / acceleration limits (docs/method.md)
    dynamic: true        # also replay with robosuite's OSC_POSE controller
  robot_view:
    fps: 20              # robot time steps per second: the dataset's frames (20: the OSC control rate)
    camera: frontview    # a camera of robosuite's Lift scene, or placement (the video's viewpoint)
    image_size: [320, 240]
  mcap: {}
  report: {}
  lerobot:
    include_failed: false
    state: eef_pose      # or joints
    image_size: [320, 240]
