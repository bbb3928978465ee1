#!/usr/bin/env bash
# Route quality over training seeds on a world no model saw (issue 10): does learning from human
# driving beat the hand-made geometric costmap, measured fairly?
#
# Two synthetic worlds with different seeds: one to train on (seed 0) and one never trained on
# (seed 1, every scene a test scene). The default config is trained once per training seed on
# the training world (its split pinned: val_fraction 0.2, no test scenes); all models are scored
# in ONE benchmark run on the unseen world, so every method plans on the same queries with the
# same settings and exactly K candidates each. The geometric baseline is tuned out of sample on
# the training world's train split (`--tune-scenes`): the generator is one region, so both
# worlds are prepared with a sites file that puts every scene in site "synth" and the unseen
# site is tuned on the training world's scenes of that site. The in-sample row
# (`geometric_insample`, tuned on the unseen world's own drives: the old default) is scored
# beside it for comparison, and the world's true cost is the oracle row.
# Printed: per method the mean and standard error over training seeds of d_F@1 (the cheapest
# route, what the robot drives) and d_F@K (the closest of K), each method's gap to the oracle as
# a share of the geometric -> oracle gap, and the paired learned - geometric (and learned - priors,
# learned - geometric_insample) difference with its Wilcoxon p-value (per-trajectory differences
# averaged over seeds; per seed in brackets).
#   bash benchmarks/route_quality.sh [--quick] [OUT]
#   env: TRAIN_SCENES (default 10), UNSEEN (default 12), EPOCHS (default 4), SEEDS (default
#        "0 1 2"), K (default 4), PY (interpreter, default .venv/bin/python)
#        VARIANTS: extra recipes trained and scored in the same run, "NAME=OVERLAY [NAME=OVERLAY...]",
#          each OVERLAY a config laid on default.yaml (fit --config configs/default.yaml --config
#          OVERLAY), trained for every seed in SEEDS as rows NAME_s<seed>, e.g. VARIANTS="irl=configs/irl.yaml"
#        BEFORE_DIR: an earlier run's folder (e.g. runs/full) whose train_s<seed>/checkpoints/last.ckpt
#          are scored as rows before_s<seed> (not retrained); its prepared worlds are linked into
#          OUT when OUT has none, so every row plans on the same unseen world
#        JOBS: fits run at once (default 1; each then gets 2/JOBS torch threads on this 2-core box)
#        CKPT: which checkpoint of each fit of this run is scored: best (default: the one its
#          checkpoint callback selected, by val_dfrechet_m in default.yaml) or last (last.ckpt)
#        VARIANTS_ONLY=1: train and score only the VARIANTS, not the default recipe (to train new
#          recipes while another run on the same OUT trains the default's; the benchmark's baseline
#          rows are the same in every scoring of one OUT, so their rows.csv pair up query by query)
#        FITS_ONLY=1: stop after the fits (a later run skips them and scores)
#        BENCH: the benchmark's folder under OUT (default benchmark; its log is OUT/BENCH.log), so a
#          second scoring of the same OUT keeps the first one's
#   --quick: 6 + 4 scenes, 2 epochs, seeds "0 1" (about 10 CPU-min; below the issue's minimums)
# Deterministic per seed; a rerun skips the worlds and fits already in OUT and refuses fits made
# with other settings. About 30 CPU-minutes with the defaults (69 min wall on 2 shared cores; README).
set -euo pipefail
cd "$(dirname "$0")/.."
QUICK=0
if [ "${1:-}" = "--quick" ]; then QUICK=1; shift; fi
if [ "$QUICK" = 1 ]; then
  : "${TRAIN_SCENES:=6}" "${UNSEEN:=4}" "${EPOCHS:=2}" "${SEEDS:=0 1}"
  OUT=${1:-runs/route_quality_quick}
else
  : "${TRAIN_SCENES:=10}" "${UNSEEN:=12}" "${EPOCHS:=4}" "${SEEDS:=0 1 2}"
  OUT=${1:-runs/route_quality}
fi
K=${K:-4}
PY=${PY:-.venv/bin/python}
VARIANTS=${VARIANTS:-}
CKPT=${CKPT:-best}
case "$CKPT" in best|last) ;; *) echo "error: CKPT: '$CKPT' is not best or last" >&2; exit 2;; esac
BEFORE_DIR=${BEFORE_DIR:-}
VARIANTS_ONLY=${VARIANTS_ONLY:-0}
FITS_ONLY=${FITS_ONLY:-0}
for FLAG in VARIANTS_ONLY FITS_ONLY; do
  case "${!FLAG}" in 0|1) ;; *) echo "error: $FLAG: '${!FLAG}' is not 0 or 1" >&2; exit 2;; esac
done
if [ "$VARIANTS_ONLY" = 1 ] && [ -z "$VARIANTS" ]; then
  echo "error: VARIANTS_ONLY=1 needs VARIANTS" >&2; exit 2
fi
BENCH=${BENCH:-benchmark}
case "$BENCH" in ""|*[!A-Za-z0-9_.-]*|.*) echo "error: BENCH: '$BENCH' is not a plain folder name" >&2; exit 2;; esac
mkdir -p "$OUT"
T0=$(date +%s)

GROUPS_EXTRA=""  # row groups besides "learned", for the table
if [ -n "$BEFORE_DIR" ]; then
  for S in $SEEDS; do
    [ -f "$BEFORE_DIR/train_s$S/checkpoints/last.ckpt" ] || {
      echo "error: $BEFORE_DIR/train_s$S/checkpoints/last.ckpt: missing (BEFORE_DIR needs one model per seed in SEEDS)" >&2
      exit 2
    }
  done
  for W in train unseen; do  # reuse the earlier run's worlds unless OUT already has its own
    if [ ! -e "$OUT/$W" ] && [ -f "$BEFORE_DIR/$W/scenes/index.json" ]; then
      ln -s "$(cd "$BEFORE_DIR/$W" && pwd)" "$OUT/$W"
    fi
  done
  GROUPS_EXTRA="before"
fi
for SPEC in $VARIANTS; do
  NAME=${SPEC%%=*}
  CFG=${SPEC#*=}
  if [ "$NAME" = "$SPEC" ] || [ -z "$NAME" ] || [ ! -f "$CFG" ]; then
    echo "error: VARIANTS: '$SPEC' must be NAME=CONFIG with an existing overlay config" >&2
    exit 2
  fi
  case "$NAME" in before|learned|s[0-9]*|*[!A-Za-z0-9_]*)
    echo "error: VARIANTS: '$NAME' is reserved or not a plain name (letters, digits, _)" >&2; exit 2;; esac
  GROUPS_EXTRA="$GROUPS_EXTRA $NAME"
done

world() {  # NAME SEED N_SCENES
  [ -f "$OUT/$1/scenes/index.json" ] && return 0
  $PY -m lightning_trav synth --out "$OUT/$1/raw" --scenes "$3" --seed "$2"
  $PY -c "import sys, pathlib; print('\n'.join(f'{p.stem},synth' for p in sorted(pathlib.Path(sys.argv[1]).glob('*.laz'))))" \
    "$OUT/$1/raw/pointcloud" > "$OUT/$1/sites.csv"
  $PY -m lightning_trav prepare --raw "$OUT/$1/raw" --out "$OUT/$1/scenes" --sites "$OUT/$1/sites.csv" --no-progress
}
world train 0 "$TRAIN_SCENES"
world unseen 1 "$UNSEEN"

# Pinned splits: the training world keeps a fifth of its scenes for validation and none for
# test; the unseen world is all test.
$PY - "$OUT" <<'EOF'
import sys
from lightning_trav.data.training.splits import make_splits, scene_entries, write_split_file
out = sys.argv[1]
ids = [e["id"] for e in scene_entries(f"{out}/train/scenes") if e["labeled"]]
write_split_file(f"{out}/train_split.json", make_splits(ids, val_fraction=0.2, test_fraction=0.0, seed=0))
unseen = [e["id"] for e in scene_entries(f"{out}/unseen/scenes") if e["labeled"]]
write_split_file(f"{out}/unseen_split.json", {"train": [], "val": [], "test": unseen})
EOF

fit_seed() {  # RUN_DIR SEED [OVERLAY]: train default.yaml (+ OVERLAY) unless RUN_DIR holds that fit
  local R=$1 S=$2 RUN_ARGS
  local CONFIGS=(--config configs/default.yaml ${3:+--config "$3"})
  RUN_ARGS="epochs=$EPOCHS scenes=$TRAIN_SCENES config=$(cat configs/default.yaml ${3:+"$3"} | sha256sum | cut -c1-12)"
  if [ -f "$R/checkpoints/last.ckpt" ]; then
    if [ "$(cat "$R/run_args.txt" 2>/dev/null)" != "$RUN_ARGS" ]; then
      echo "error: $R was trained with other settings ($(cat "$R/run_args.txt" 2>/dev/null || echo unknown)); use another OUT" >&2
      exit 1
    fi
    return 0
  fi
  mkdir -p "$R"
  $PY -m lightning_trav fit "${CONFIGS[@]}" --data.scenes_root "$OUT/train/scenes" \
    --data.split_file "$OUT/train_split.json" --seed_everything "$S" --trainer.max_epochs "$EPOCHS" \
    --trainer.default_root_dir "$R" --trainer.logger configs/logger_csv.yaml \
    --trainer.logger.init_args.save_dir "$R" --trainer.enable_progress_bar false > "$R/fit.log" 2>&1 \
    || { echo "error: fit $R failed; see $R/fit.log" >&2; tail -5 "$R/fit.log" >&2; return 1; }
  echo "$RUN_ARGS" > "$R/run_args.txt"
}

scored() {  # RUN_DIR -> the checkpoint scored (CKPT): the callback's best_model_path, else last.ckpt
  local LAST="$1/checkpoints/last.ckpt"
  if [ "$CKPT" = last ]; then echo "$LAST"; return 0; fi
  $PY - "$LAST" <<'PYEOF'
import os, sys
import torch
last = sys.argv[1]
state = torch.load(last, map_location="cpu", weights_only=True).get("callbacks", {})
best = [v.get("best_model_path") for k, v in state.items() if k.startswith("ModelCheckpoint")]
print(next((b for b in best if b and os.path.isfile(b)), last))
PYEOF
}

JOBS=${JOBS:-1}
THREADS=$(( 2 / JOBS > 0 ? 2 / JOBS : 1 ))
FITS=()
for S in $SEEDS; do
  [ "$VARIANTS_ONLY" = 1 ] || FITS+=("$OUT/train_s$S $S")
  for SPEC in $VARIANTS; do FITS+=("$OUT/${SPEC%%=*}_s$S $S ${SPEC#*=}"); done
done
RUNNING=0
for F in "${FITS[@]}"; do
  # shellcheck disable=SC2086  # F is "RUN_DIR SEED [OVERLAY]"
  OMP_NUM_THREADS=$THREADS fit_seed $F &
  RUNNING=$((RUNNING + 1))
  if [ "$RUNNING" -ge "$JOBS" ]; then wait -n; RUNNING=$((RUNNING - 1)); fi
done
while [ "$RUNNING" -gt 0 ]; do wait -n; RUNNING=$((RUNNING - 1)); done
if [ "$FITS_ONLY" = 1 ]; then
  echo "fitted (FITS_ONLY): ${FITS[*]}"
  exit 0
fi

MODELS=()
for S in $SEEDS; do
  [ "$VARIANTS_ONLY" = 1 ] || MODELS+=(--model "s$S=$(scored "$OUT/train_s$S")")
  for SPEC in $VARIANTS; do
    MODELS+=(--model "${SPEC%%=*}_s$S=$(scored "$OUT/${SPEC%%=*}_s$S")")
  done
  if [ -n "$BEFORE_DIR" ]; then
    MODELS+=(--model "before_s$S=$BEFORE_DIR/train_s$S/checkpoints/last.ckpt")
  fi
done

B="$OUT/$BENCH"
$PY -m lightning_trav benchmark --scenes "$OUT/unseen/scenes" --split-file "$OUT/unseen_split.json" --split test \
  --tune-scenes "$OUT/train/scenes" --tune-split-file "$OUT/train_split.json" --tune-split train --tune-in-sample \
  "${MODELS[@]}" --oracle-costmap "truth=$OUT/unseen/raw/truth/{scene}_cost.tif" --k "$K" \
  --no-figures --no-progress --out "$B" > "$OUT/$BENCH.log"

GROUPS_EXTRA="$GROUPS_EXTRA" VARIANTS_ONLY="$VARIANTS_ONLY" $PY - "$B" "$(( $(date +%s) - T0 ))" $SEEDS <<'EOF'
import csv, json, math, os, sys
import numpy as np
from lightning_trav.benchmark.stats import paired_wilcoxon
b, wall, seeds = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
extra = os.environ.get("GROUPS_EXTRA", "").split()  # before, VARIANTS names: one row per group
doc = json.load(open(f"{b}/table.json"))
kinds = {m["method"]: m["kind"] for m in doc["methods"]}
rows = list(csv.DictReader(open(f"{b}/rows.csv")))
learned = [f"s{s}" for s in seeds]
per: dict = {}
for r in rows:
    if r["status"] == "ok":
        per.setdefault((r["scene"], r["trajectory_id"]), {})[r["method"]] = (float(r["d_frechet_1_m"]), float(r["d_frechet_m"]))
common = sorted(q for q, v in per.items() if set(v) == set(kinds))  # planned by every method
n_q = len({(r["scene"], r["trajectory_id"]) for r in rows})
print(f"Unseen world: {len(doc['scenes'])} scenes, {n_q} goal-directed test trajectories, {len(common)} planned by every "
      f"method; K = {doc['settings']['k']} candidates for every method (mean "
      f"{np.mean([m['n_candidates_mean'] for m in doc['methods']]):.2f}); {len(seeds)} training seeds; wall {wall / 60:.1f} min")
for key, w in (("geometric", doc["geometric_weights"]), ("geometric_insample", doc["geometric_insample_weights"])):
    for site, v in w.items():
        print(f"  {key} weights, site {site}: tuned on {v['tuned_on_kind']} ({v['n_trajectories']} trajectories of "
              f"{len(v['tuned_on'])} scenes): " + ", ".join(f"{f} {x:.2f}" for f, x in v["weights"].items() if x > 0))
arr = {m: np.array([per[q][m] for q in common]) for m in kinds}  # (n, 2): d_F@1, d_F@K
seeded = {} if os.environ.get("VARIANTS_ONLY") == "1" else {"learned": learned}
seeded.update({g: [f"{g}_s{s}" for s in seeds] for g in extra})
grouped = {m for ms in seeded.values() for m in ms}
groups = {**seeded, **{m: [m] for m in kinds if m not in grouped}}
def se(v): return float(np.std(v, ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")
mean = {g: [float(np.mean([arr[m][:, j].mean() for m in ms])) for j in (0, 1)] for g, ms in groups.items()}
ora = "truth" if "truth" in groups else None
print("\n| method | kind | d_F@1 (m), mean (s.e. over seeds) | d_F@K (m), mean (s.e.) | gap to oracle / geometric gap, @1 | @K |")
print("|---|---|---|---|---|---|")
for g, ms in groups.items():
    cells = []
    for j in (0, 1):
        v = [arr[m][:, j].mean() for m in ms]
        cells.append(f"{np.mean(v):.2f} ({se(v):.2f})" if len(v) > 1 else f"{v[0]:.2f}")
    share = []
    for j in (0, 1):
        den = mean["geometric"][j] - mean[ora][j] if ora and "geometric" in mean else float("nan")
        share.append(f"{(mean[g][j] - mean[ora][j]) / den:.2f}" if ora and abs(den) > 1e-9 else "-")
    kind = "learned" if g in seeded else kinds[g]
    print(f"| {g}{' (' + ', '.join(ms) + ')' if g in seeded else ''} | {kind} | {cells[0]} | {cells[1]} | {share[0]} | {share[1]} |")
for ref in ("geometric", "priors", "geometric_insample"):
    if ref not in arr:
        continue
    for g, ms in seeded.items():
        for j, name in ((0, "d_F@1"), (1, "d_F@K")):
            d = [arr[m][:, j] - arr[ref][:, j] for m in ms]
            per_seed = [float(x.mean()) for x in d]
            avg = np.mean([arr[m][:, j] for m in ms], axis=0)
            p = paired_wilcoxon(avg, arr[ref][:, j])
            p_seed = [paired_wilcoxon(arr[m][:, j], arr[ref][:, j]) for m in ms]
            win = float(np.mean(avg < arr[ref][:, j]))
            print(f"{g} - {ref}, {name}: {np.mean(per_seed):+.2f} m (s.e. {se(per_seed):.2f} over seeds; per seed "
                  f"{' '.join(f'{x:+.2f}' for x in per_seed)}), Wilcoxon p {p:.2g} on the seed-averaged per-trajectory "
                  f"differences (per seed {' '.join(f'{x:.2g}' for x in p_seed)}), {g} closer in {win:.2f} of queries")
EOF
echo "scored ($CKPT): ${MODELS[*]}"
echo "results: $B (table.md, rows.csv); benchmark log: $OUT/$BENCH.log"
