# Fine-tuning a pretrained model on your own prepared scenes (docs/training.md). An overlay on
# default.yaml; the network block must be the one the pretraining used (default.yaml's here):
#   python -m lightning_trav fit --config configs/default.yaml --config configs/finetune.yaml \
#       --data.init_args.scenes_root data/scenes \
#       [--model.init_args.init_weights runs/pretrain_synth/checkpoints/<best>.ckpt]
# init_weights copies the network weights only: optimiser, epoch and schedule start afresh, so
# the lower lr and the short schedule below are the fine-tuning's own. A resume of this fit
# (--ckpt_path) restores its own weights and does not read init_weights again.
trainer:
  max_epochs: 4
  default_root_dir: runs/finetune
  logger:
    init_args:
      name: finetune
model:
  init_args:
    init_weights: runs/pretrain_synth/checkpoints/last.ckpt
    lr: 0.0005
    warmup_steps: 0
data:
  init_args:
    scenes_root: data/scenes
