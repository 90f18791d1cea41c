# The paper's protocol (docs/reproduce.md): OakInk-v1 official test split, hand-over excluded: Table 1, OakInk-V1
#   compose import oakink --src OAKINK_ROOT --split split0 --subset test --out data/paper/oakink_split0_test
# Perception as in the paper: SAM 3 masks, Flow3R point maps, WiLoR hands; put their weights under
# weights/ (no hub is reached from here). Without them, use mask/hands provided and pointmap rgbd.
store: ../../runs/paper/oakink_split0_test
corpus: ../../data/paper/oakink_split0_test/manifest.csv
stages:
  decode: {}
  mask: {backend: {name: sam3, model: ../../weights/sam3, device: auto}}
  pointmap: {backend: {name: flow3r, checkpoint: ../../weights/flow3r.pt, device: auto}}
  hands: {backend: {name: wilor, pretrained_dir: ../../weights/wilor, device: auto}}
  compose: {checkpoint: ../../runs/paper/train/model, device: auto}
  anchor: {}
