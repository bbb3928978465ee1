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
# Each stage's wall time and CPU time (user + sys of its processes, all threads: on a shared
# machine the wall time grows with the load, the CPU time does not), printed as it ends and
# summed at the end; also written to $OUT/stage_times.tsv.
STAGE="" STAGE_T0=0 STAGE_CPU0=0 DEMO_T0=$(date +%s.%N)
printf 'stage\twall_s\tcpu_s\n' > "$OUT/stage_times.tsv"
CPU=0
children_cpu() {  # CPU=user + sys seconds of this shell's finished child processes (and theirs) so far
  times > "$OUT/.times"  # in this shell: `times` in a $(...) subshell would count the subshell's children
  CPU=$(tail -n 1 "$OUT/.times" | awk '{ split($1, u, /[ms]/); split($2, s, /[ms]/); print u[1] * 60 + u[2] + s[1] * 60 + s[2] }')
  rm -f "$OUT/.times"
}
stage() {  # stage NAME: end the current stage (print and record its times) and start NAME ("": none)
  local now cpu
  now=$(date +%s.%N); children_cpu; cpu=$CPU
  if [ -n "$STAGE" ]; then
    awk -v n="$STAGE" -v w="$now" -v w0="$STAGE_T0" -v c="$cpu" -v c0="$STAGE_CPU0" -v f="$OUT/stage_times.tsv" \
      'BEGIN { printf "   (%s: %.1f s wall, %.1f s CPU)\n", n, w - w0, c - c0
               printf "%s\t%.1f\t%.1f\n", n, w - w0, c - c0 >> f }'
  fi
  STAGE=$1 STAGE_T0=$now STAGE_CPU0=$cpu
}
stage synth
echo "== 1/6 synth: $SCENES synthetic scenes of 300 m x 300 m -> $OUT/raw"
$PY -m lightning_trav synth --out "$OUT/raw" --scenes "$SCENES" --seed 0

stage prepare
echo "== 2/6 prepare: co-registered scenes -> $OUT/scenes"
$PY -m lightning_trav prepare --raw "$OUT/raw" --out "$OUT/scenes"

stage fit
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
stage benchmark
echo "== 4/6 benchmark: held-out scenes, learned vs baselines -> $OUT/benchmark"
$PY -m lightning_trav benchmark --scenes "$OUT/scenes" --split test --model "$CKPT" \
  --oracle-costmap "truth=$OUT/raw/truth/{scene}_cost.tif" --no-progress --out "$OUT/benchmark"

stage export
echo "== 5/6 export: ONNX with CPU parity -> $OUT/model.onnx"
$PY -m lightning_trav export --ckpt "$CKPT" --out "$OUT/model.onnx"

stage onboard
echo "== 6/6 onboard: route on a held-out scene -> $OUT/onboard"
TEST_SCENE=$($PY -c "
from lightning_trav.data.training.splits import scene_split
print(scene_split('$OUT/scenes', 'test')[0])")
$PY -m lightning_trav onboard --model "$OUT/model.onnx" --scene "$TEST_SCENE" --out "$OUT/onboard"

# The real Autzen sample (LiDAR in Oregon Lambert US feet + JPEG orthophoto) when the team's
# shared data is present: prepare it and plan on it with the same model.
AUTZEN=../shared/data/real/autzen
if [ -d "$AUTZEN" ]; then
  stage autzen
  echo "== extra: real Autzen scene -> $OUT/autzen"
  RAW="$OUT/autzen/raw"; mkdir -p "$RAW/pointcloud" "$RAW/geotiff"
  ln -sf "$(realpath $AUTZEN/autzen_trim.laz)" "$RAW/pointcloud/autzen.laz"
  for f in autzen.jpg autzen.wld autzen.jpg.aux.xml; do ln -sf "$(realpath $AUTZEN/$f)" "$RAW/geotiff/$f"; done
  $PY -m lightning_trav prepare --raw "$RAW" --out "$OUT/autzen/scenes" --require lidar,imagery
  $PY -m lightning_trav onboard --model "$OUT/model.onnx" --scene "$OUT/autzen/scenes/autzen" \
    --start-utm 494128.3,4877559.6 --goal-utm 494469.7,4877469.3 --allow-res-mismatch --out "$OUT/autzen/onboard"
fi
stage ""
children_cpu
awk -v w="$(date +%s.%N)" -v w0="$DEMO_T0" -v c="$CPU" -v o="$OUT" \
  'BEGIN { printf "demo: %.1f s wall, %.1f s CPU (per stage: %s/stage_times.tsv)\n", w - w0, c, o }'
echo "demo finished: outputs under $OUT/"
