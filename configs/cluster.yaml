# A run on a Ray cluster: submit it with
#   compose submit configs/cluster.yaml --address http://HEAD:8265
# or, on a machine of the cluster, `compose run configs/cluster.yaml`.
# The store is object storage the whole cluster reaches (AWS_* credentials from the environment;
# add ?endpoint_override=HOST:PORT&scheme=http for MinIO or another S3-compatible server).
# The corpus manifest travels with the uploaded working directory; its video URIs must be
# readable from every node (s3:// URIs or a shared file system).
store: s3://compose-pipeline/runs/cluster
corpus: ../data/corpus/manifest.csv
executor:
  kind: ray
  address: auto            # the cluster this driver runs on
  stages:                  # Ray scheduling per stage: actors for stages that load models, tasks otherwise
    decode: {num_cpus: 1, concurrency: 16}
    mask: {concurrency: 8}
    pointmap: {concurrency: 4, num_gpus: 1}
    hands: {concurrency: 8}
    compose: {concurrency: 4, num_gpus: 0.5}
    feasibility: {concurrency: 8}
    robot_view: {concurrency: 8}
# Only what differs from a default is written here: `compose config explain [STAGE]` lists every parameter.
stages:                    # real footage: each stage's defaults (the weight-free classical mask, metric depth
  decode: {}               # with Depth Anything V2, MediaPipe hands, the shipped cpu checkpoint)
  mask: {}
  # the paper's segmenter, on GPU workers (give the mask entry above num_gpus: 1):
  # mask: {backend: {name: sam3, model: facebook/sam3, device: cuda}}
  pointmap: {}
  hands: {}
  # the paper's hand estimator, once WiLoR-mini and its weights are installed on every node:
  # hands: {backend: {name: wilor, pretrained_dir: /opt/wilor, device: cuda}}
  compose: {}
  anchor: {}
  feasibility: {}
  robot_view: {}
  mcap: {}
  report: {}
  catalog: {}
  lerobot: {}
