# The paper's protocol (docs/reproduce.md): HO-3D v2 evaluation split: Table 1, HO-3D V2
#   compose import ho3d --src HO3D_V2_ROOT --split evaluation --out data/paper/ho3d_v2_evaluation
# Perception as in the paper: SAM 3 masks, Flow3R point maps, WiLoR hands; put their weights under
# weights/ (no hub is reached from here). Without them, use mask/hands provided and pointmap rgbd.
store: ../../runs/paper/ho3d_v2_evaluation
corpus: ../../data/paper/ho3d_v2_evaluation/manifest.csv
stages:
  decode: {}
  mask: {backend: {name: sam3, model: ../../weights/sam3, device: auto}}
  pointmap: {backend: {name: flow3r, checkpoint: ../../weights/flow3r.pt, device: auto}}
  hands: {backend: {name: wilor, pretrained_dir: ../../weights/wilor, device: auto}}
  compose: {checkpoint: ../../runs/paper/train/model, device: auto}
  anchor: {}
