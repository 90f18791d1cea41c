# The evaluation protocol (docs/method.md): the selection corpus: every choice (training variants, the constant-alpha baseline, anchoring and confidence thresholds) is made here.
#   compose synth --out data/protocol/selection --videos 16 --seed 7
#   compose run configs/protocol/selection.yaml
# make protocol runs the whole protocol and writes runs/protocol/eval_<corpus>.json.
store: ../../runs/protocol/selection
corpus: ../../data/protocol/selection/manifest.csv
stages:
  decode: {}
  hands: {backend: {name: synthetic}}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
  compose: {}
  anchor: {}
