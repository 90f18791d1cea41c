# The paper's protocol (docs/reproduce.md): DexYCB S3 test split (3 unseen objects, 150 sequences): Table 1, DexYCB
#   compose import dexycb --src DEXYCB_ROOT --split s3 --subset test --out data/paper/dexycb_s3_test
# Perception as in the paper: SAM 3 masks, Flow3R point maps, WiLoR hands; put their weights under
# weights/ (no hub is reached from here). Without them, use mask/hands provided and pointmap rgbd.
store: ../../runs/paper/dexycb_s3_test
corpus: ../../data/paper/dexycb_s3_test/manifest.csv
stages:
  decode: {}
  mask: {backend: {name: sam3, model: ../../weights/sam3, device: auto}}
  pointmap: {backend: {name: flow3r, checkpoint: ../../weights/flow3r.pt, device: auto}}
  hands: {backend: {name: wilor, pretrained_dir: ../../weights/wilor, device: auto}}
  compose: {checkpoint: ../../runs/paper/train/model, device: auto}
  anchor: {}
