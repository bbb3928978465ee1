#!/usr/bin/env bash
# The main job on the embedded default: synthetic world -> prepare -> fit -> benchmark ->
# export -> onboard route. Called by `make demo`; OUT defaults to demo_out/.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-demo_out}
PY=${PY:-.venv/bin/python}
SCENES=${DEMO_SCENES:-6}
EPOCHS=${DEMO_EPOCHS:-6}
mkdir -p "$OUT"

echo "== 1/6 synth: $SCENES synthetic scenes of 300 m x 300 m -> $OUT/raw"
$PY -m lightning_trav synth --out "$OUT/raw" --scenes "$SCENES" --seed 0

echo "== 2/6 prepare: co-registered scenes -> $OUT/scenes"
$PY -m lightning_trav prepare --raw "$OUT/raw" --out "$OUT/scenes"

echo "== 3/6 fit: default config, $EPOCHS epochs on CPU -> $OUT/train"
$PY -m lightning_trav fit --config configs/default.yaml \
  --data.scenes_root "$OUT/scenes" --trainer.max_epochs "$EPOCHS" \
  --trainer.default_root_dir "$OUT/train"
# fit writes the file name of the checkpoint it selected (by val_dfrechet_m) to best.txt
BEST="$OUT/train/checkpoints/best.txt"
[ -f "$BEST" ] || { echo "error: $BEST: fit recorded no selected checkpoint" >&2; exit 1; }
CKPT="$OUT/train/checkpoints/$(head -n 1 "$BEST")"
[ -f "$CKPT" ] || { echo "error: $BEST: names $CKPT, which does not exist" >&2; exit 1; }
echo "selected checkpoint: $CKPT (learning curves: $OUT/train/checkpoints/learning_curves.png)"

# The fair defaults: the geometric baseline is tuned on the site's training drives (never the
# test drives), every method plans exactly K candidates, d_F@1 (the route the robot drives) and
# d_F@K are both reported; the world's true cost is the oracle row.
echo "== 4/6 benchmark: held-out scenes, learned vs baselines -> $OUT/benchmark"
$PY -m lightning_trav benchmark --scenes "$OUT/scenes" --split test --model "$CKPT" \
  --oracle-costmap "truth=$OUT/raw/truth/{scene}_cost.tif" --no-progress --out "$OUT/benchmark"

echo "== 5/6 export: ONNX with CPU parity -> $OUT/model.onnx"
$PY -m lightning_trav export --ckpt "$CKPT" --out "$OUT/model.onnx"

echo "== 6/6 onboard: route on a held-out scene -> $OUT/onboard"
TEST_SCENE=$($PY -c "
from lightning_trav.data.training.splits import scene_split
print(scene_split('$OUT/scenes', 'test')[0])")
$PY -m lightning_trav onboard --model "$OUT/model.onnx" --scene "$TEST_SCENE" --out "$OUT/onboard"

# The real Autzen sample (LiDAR in Oregon Lambert US feet + JPEG orthophoto) when the team's
# shared data is present: prepare it and plan on it with the same model.
AUTZEN=../shared/data/real/autzen
if [ -d "$AUTZEN" ]; then
  echo "== extra: real Autzen scene -> $OUT/autzen"
  RAW="$OUT/autzen/raw"; mkdir -p "$RAW/pointcloud" "$RAW/geotiff"
  ln -sf "$(realpath $AUTZEN/autzen_trim.laz)" "$RAW/pointcloud/autzen.laz"
  for f in autzen.jpg autzen.wld autzen.jpg.aux.xml; do ln -sf "$(realpath $AUTZEN/$f)" "$RAW/geotiff/$f"; done
  $PY -m lightning_trav prepare --raw "$RAW" --out "$OUT/autzen/scenes" --require lidar,imagery
  $PY -m lightning_trav onboard --model "$OUT/model.onnx" --scene "$OUT/autzen/scenes/autzen" \
    --start-utm 494128.3,4877559.6 --goal-utm 494469.7,4877469.3 --allow-res-mismatch --out "$OUT/autzen/onboard"
fi
echo "demo finished: outputs under $OUT/"
