# The evaluation protocol (docs/method.md): a test corpus: looked at only to report, never for a choice.
#   compose synth --out data/protocol/test_25 --videos 16 --seed 25
#   compose run configs/protocol/test_25.yaml
# make protocol runs the whole protocol and writes runs/protocol/eval_<corpus>.json.
store: ../../runs/protocol/test_25
corpus: ../../data/protocol/test_25/manifest.csv
stages:
  decode: {}
  hands: {backend: {name: synthetic}}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
  compose: {}
  anchor: {}
