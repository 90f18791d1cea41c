# The paper's protocol (docs/reproduce.md): DexYCB S3 training split (17 objects), training inputs
#   compose import dexycb --src DEXYCB_ROOT --split s3 --subset train --out data/paper/dexycb_s3_train
# Perception as in the paper: SAM 3 masks, Flow3R point maps, WiLoR hands; put their weights under
# weights/ (no hub is reached from here). Without them, use mask/hands provided and pointmap rgbd.
store: ../../runs/paper/dexycb_s3_train
corpus: ../../data/paper/dexycb_s3_train/manifest.csv
stages:
  decode: {}
  mask: {backend: {name: sam3, model: ../../weights/sam3, device: auto}}
  pointmap: {backend: {name: flow3r, checkpoint: ../../weights/flow3r.pt, device: auto}}
  hands: {backend: {name: wilor, pretrained_dir: ../../weights/wilor, device: auto}}
