# The evaluation protocol (docs/method.md): a diverse test corpus: looked at only to report, never for a choice.
#   compose synth --out data/protocol/diverse_27 --videos 16 --seed 27 --variety diverse
#   compose run configs/protocol/diverse_27.yaml
# make protocol runs the whole protocol and writes runs/protocol/eval_<corpus>.json.
store: ../../runs/protocol/diverse_27
corpus: ../../data/protocol/diverse_27/manifest.csv
stages:
  decode: {}
  hands: {backend: {name: synthetic}}
  mask: {backend: {name: synthetic}}
  pointmap: {backend: {name: synthetic}}
  compose: {}
  anchor: {}
