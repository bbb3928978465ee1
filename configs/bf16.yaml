# The default network trained under bfloat16 autocast (Lightning's bf16-mixed: convolutions in
# bf16; weights, optimiser and loss in fp32) and held channels-last (NHWC). On a CPU with native
# bf16 (AVX512-BF16 or AMX) a step takes 0.44x the default's CPU time (benchmarks/bench_train_step.py,
# variant bf16_channels_last); elsewhere bf16 is emulated and slower. Checkpoints, export and
# inference stay fp32. Laid on default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/bf16.yaml
trainer:
  precision: bf16-mixed
model:
  init_args:
    channels_last: true
