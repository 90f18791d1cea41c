# Trains the shipped `cpu` ComPose checkpoint (workers/compose/checkpoints/cpu) on both halves of the
# training corpus, classic and diverse:
#   compose synth --out data/train --videos 100 --seed 100
#   compose synth --out data/train_diverse --videos 100 --seed 200 --variety diverse
#   compose train configs/train_cpu.yaml
# Relative paths are relative to this file's directory. Rerun the command to resume.
run: [train_corpus.yaml, train_diverse_corpus.yaml]
out: ../runs/train/compose-cpu
seed: 0
threads: 2
model: {preset: cpu, evidence: true}  # evidence: the measured cue features of workers/compose/evidence.py
data:
  max_gap: 3            # gaps between window frames are drawn from 1..max_gap
  windows_per_video: 16 # per epoch and video (200 videos: the 2880 windows an epoch of the classic half alone had)
  val_videos: 10        # per run: the last 10 videos by id of each are held out; model/ is their best epoch
  colour_augment: 0.8   # share of windows recoloured, so the heads cannot tell training clips apart by colour
drift: {weight: 1.0, frames: 12, segments: 4}  # the drift loss over 12-frame chains (docs/method.md)
optim: {epochs: 20, batch_size: 32, lr: 1.0e-3, weight_decay: 1.0e-4}  # lr: see the README
object_cue: {max_points: 1500}
