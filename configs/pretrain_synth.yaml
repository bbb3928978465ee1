# Pretraining on a large synthetic world (docs/training.md): many scenes, a longer schedule.
# An overlay on default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/pretrain_synth.yaml
# The world: several generator seeds merged into one prepared scenes root (docs/training.md),
# ideally at the LiDAR cell sizes of the scenes you will fine-tune on (prepare --g-res): the
# checkpoint records the median and range of its scenes' cell sizes, onboard refuses scenes
# outside that range, and fine-tuning warns when the pretraining grid differs.
trainer:
  max_epochs: 30
  default_root_dir: runs/pretrain_synth
  logger:
    init_args:
      name: pretrain_synth
model:
  init_args:
    warmup_steps: 200
    val_routes: 32  # more validation scenes: a steadier route metric
data:
  init_args:
    scenes_root: data/pretrain/scenes
    samples_per_epoch: 2000  # ~10 crops per scene and epoch on a 200-scene world
    eval_samples_per_scene: 8
