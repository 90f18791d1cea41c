# The evaluation protocol (docs/method.md): the diverse selection corpus: with selection.yaml, where every choice is made.
#   compose synth --out data/protocol/selection_diverse --videos 16 --seed 7 --variety diverse
#   compose run configs/protocol/selection_diverse.yaml
# make protocol runs the whole protocol and writes runs/protocol/eval_<corpus>.json.
store: ../../runs/protocol/selection_diverse
corpus: ../../data/protocol/selection_diverse/manifest.csv
stages:
  decode: {}
  hands: {backend: {name: synthetic}}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
  compose: {}
  anchor: {}
