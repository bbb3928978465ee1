# configs/fast.yaml trained under bfloat16 autocast (Lightning's bf16-mixed: convolutions in
# bf16, weights, optimiser and loss in fp32). Pays on CPUs with native bf16 (AVX512-BF16, AMX);
# elsewhere bf16 is emulated and slower. Checkpoints, export and inference stay fp32. Laid on
# default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/fast_bf16.yaml
trainer:
  precision: bf16-mixed
model:
  init_args:
    network:
      lidar_full_width: 32
      decoder_width: 16
