# The diverse half of what ComPose is trained on (procedural objects; tipping, rolling, pushing, turning
# in the hand, carrying; left and right hands; distractors), rendered with
#   compose synth --out data/train_diverse --videos 100 --seed 200 --variety diverse
# through the same perception stages (synthetic backends) as train_corpus.yaml.
store: ../runs/train-corpus-diverse
corpus: ../data/train_diverse/manifest.csv
stages:
  decode: {}
  hands: {backend: {name: synthetic}}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
