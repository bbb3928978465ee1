# A CSV logger instead of wandb: --trainer.logger configs/logger_csv.yaml
class_path: lightning.pytorch.loggers.CSVLogger
init_args:
  save_dir: runs
  name: csv
