#!/usr/bin/env bash
# Corridor ablation (issue 3): on held-out synthetic scenes, does the full loss (D) give a higher
# mean T on dense corridors than on sparse alternatives between the same endpoints, and a
# larger gap than the corridor-only loss (A)? Trains A and D with the same data, split and
# schedule on CPU, then scores both checkpoints with `benchmark` (corridor table included).
#   bash benchmarks/ablation_corridors.sh [OUT] ; env: SCENES (default 6), EPOCHS (default 12)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/ablation_corridors}
PY=.venv/bin/python
SCENES=${SCENES:-6}
EPOCHS=${EPOCHS:-12}
mkdir -p "$OUT"
[ -f "$OUT/scenes/index.json" ] || {
  $PY -m lightning_trav synth --out "$OUT/raw" --scenes "$SCENES" --seed 0
  $PY -m lightning_trav prepare --raw "$OUT/raw" --out "$OUT/scenes"
}
for V in A D; do
  [ -f "$OUT/train_$V/checkpoints/last.ckpt" ] && continue
  $PY -m lightning_trav fit --config "configs/ablation_$V.yaml" --data.scenes_root "$OUT/scenes" \
    --trainer.max_epochs "$EPOCHS" --trainer.default_root_dir "$OUT/train_$V" \
    --trainer.logger configs/logger_csv.yaml --trainer.logger.init_args.save_dir "$OUT/train_$V"
done
$PY -m lightning_trav benchmark --scenes "$OUT/scenes" --split test \
  --model "A=$OUT/train_A/checkpoints/last.ckpt" --model "D=$OUT/train_D/checkpoints/last.ckpt" \
  --out "$OUT/benchmark"
echo "corridor table: $OUT/benchmark (dense vs sparse mean T per method; Delta = T_dense - T_sparse)"
