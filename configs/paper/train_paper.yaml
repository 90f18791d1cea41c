# The paper's training (docs/reproduce.md): the `paper` preset (DINOv2 ViT-S/14 on 224-pixel crops),
# AdamW, batch 128, lr 1e-4, weight decay 1e-4, cosine schedule over 30 epochs, on DexYCB S3 train + val
# (the paper adds HOI4D: `compose import hoi4d`, then add its run config to `run:`; docs/reproduce.md).
#   compose train configs/paper/train_paper.yaml
run: [dexycb_s3_train.yaml, dexycb_s3_val.yaml]
out: ../../runs/paper/train
threads: 16
device: auto          # CUDA when visible (the paper trained on one GPU)
model: {preset: paper, evidence: true, overrides: {backbone_id: ../../weights/dinov2-small}}
data: {max_gap: 3, val_videos: 40, colour_augment: 0}  # frozen DINOv2: each frame encoded once, cached in <out>/features
optim: {epochs: 30, batch_size: 128, lr: 1.0e-4, weight_decay: 1.0e-4}
