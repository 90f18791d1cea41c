# A run on a Ray cluster: submit it with
#   compose submit configs/cluster.yaml --address http://HEAD:8265
# or, on a machine of the cluster, `compose run configs/cluster.yaml`.
# The store is object storage the whole cluster reaches (AWS_* credentials from the environment;
# add ?endpoint_override=HOST:PORT&scheme=http for MinIO or another S3-compatible server).
# The corpus manifest travels with the uploaded working directory; its video URIs must be
# readable from every node (s3:// URIs or a shared file system).
store: s3://compose-pipeline/runs/cluster
corpus: ../data/corpus/manifest.csv
seed: 0
executor:
  kind: ray
  address: auto            # the cluster this driver runs on
  quarantine_after: 3      # a video that kills its worker this many times is quarantined
  stages:                  # Ray scheduling per stage: actors for stages that load models, tasks otherwise
    decode: {num_cpus: 1, concurrency: 16}
    mask: {concurrency: 8, batch_size: 1}
    pointmap: {concurrency: 4, num_gpus: 1, batch_size: 1}
    hands: {concurrency: 8, batch_size: 1}
    compose: {concurrency: 4, num_gpus: 0.5, batch_size: 1}
    feasibility: {concurrency: 8, batch_size: 1}
    robot_view: {concurrency: 8, batch_size: 1}
stages:                    # real footage: the weight-free mask, metric depth on GPUs, MediaPipe hands
  decode: {max_frames: 300, long_side: 640}
  mask: {min_area_px: 100, backend: {name: classical}}
  # the paper's segmenter, on GPU workers (give the mask entry above num_gpus: 1):
  # mask: {min_area_px: 100, backend: {name: sam3, model: facebook/sam3, device: cuda}}
  pointmap: {max_points: 5000, backend: {name: depth, model: depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf}}
  hands: {backend: {name: mediapipe}}
  # the paper's hand estimator, once WiLoR-mini and its weights are installed on every node:
  # hands: {backend: {name: wilor, pretrained_dir: /opt/wilor, device: cuda}}
  compose: {checkpoint: null, device: auto}
  anchor: {every: 6}
  feasibility: {time_scale: 1.0}
  robot_view: {}
  mcap: {}
  report: {}
  catalog: {}
  lerobot: {}
