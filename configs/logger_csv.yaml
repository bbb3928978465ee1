# A CSV logger instead of wandb: --trainer.logger configs/logger_csv.yaml
# (folder: add --trainer.logger.init_args.save_dir DIR; metrics land in DIR/csv/version_N/metrics.csv)
class_path: lightning.pytorch.loggers.CSVLogger
init_args:
  save_dir: runs
  name: csv
