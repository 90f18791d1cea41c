# The inputs ComPose is trained on: a synthetic corpus rendered with
#   compose synth --out data/train --videos 100 --seed 100
# through the same perception stages (synthetic backends) as configs/local.yaml.
store: ../runs/train-corpus
corpus: ../data/train/manifest.csv
stages:
  decode: {}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
  hands: {backend: {name: synthetic}}
