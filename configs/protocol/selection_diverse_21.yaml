# The evaluation protocol (docs/method.md): a further diverse selection corpus (seed 21; with 19, 21 and 23
# rendered for the rolling cue's choices, docs/method.md, "Rolling"); never used for training or as a test.
#   compose synth --out data/protocol/selection_diverse_21 --videos 16 --seed 21 --variety diverse
#   compose run configs/protocol/selection_diverse_21.yaml
# make protocol runs the whole protocol and writes runs/protocol/eval_<corpus>.json.
store: ../../runs/protocol/selection_diverse_21
corpus: ../../data/protocol/selection_diverse_21/manifest.csv
stages:
  decode: {}
  hands: {backend: {name: synthetic}}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
  compose: {}
  anchor: {}
