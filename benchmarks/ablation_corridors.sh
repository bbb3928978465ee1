#!/usr/bin/env bash
# Corridor ablation (issue 3): on held-out synthetic scenes, does the full loss (D) give a higher
# mean T on dense corridors than on sparse alternatives between the same endpoints, and a
# larger gap than the corridor-only loss (A)?
#
# Trains A and D (default.yaml + the overlay configs/ablation_{A,D}.yaml: the paper's two heads) on one synthetic world
# (seed 0; its own train/val split) with the same data, network and schedule, once per training
# seed, and scores each seed's pair on a second world that no model saw (seed 1), with the
# world's true cost as an oracle row and the loss's LiDAR priors as a costmap. Per seed it prints
# the corridor table (Delta = T_dense - T_sparse; "Delta - Delta(A)" is paired over the same
# corridor pairs) and each model's agreement with the true cost, then over seeds: the gaps, the
# paired D - A with its standard error, agreement with the true cost and route d_F.
#   bash benchmarks/ablation_corridors.sh [OUT]
#   env: SCENES (training world, default 6), HELDOUT (held-out world, default 4),
#        EPOCHS (default 12), SEEDS (training seeds, default 0-9: one seed's gap is noisy),
#        FIT_ARGS (extra `fit` arguments for both variants, split on spaces, e.g.
#        "--model.network.trav_coupling true" for default.yaml's coupled network)
# A rerun skips the fits already in OUT, and refuses when they were made with other EPOCHS,
# FIT_ARGS or configs: give each setting its own OUT.
# About 35 minutes on 2 CPU cores with the defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/ablation_corridors}
PY=.venv/bin/python
SCENES=${SCENES:-6}
HELDOUT=${HELDOUT:-4}
EPOCHS=${EPOCHS:-12}
SEEDS=${SEEDS:-0 1 2 3 4 5 6 7 8 9}
read -r -a FIT_EXTRA <<< "${FIT_ARGS:-}"
mkdir -p "$OUT"

world() {  # NAME SEED N_SCENES
  [ -f "$OUT/$1/scenes/index.json" ] && return 0
  $PY -m lightning_trav synth --out "$OUT/$1/raw" --scenes "$3" --seed "$2"
  $PY -m lightning_trav prepare --raw "$OUT/$1/raw" --out "$OUT/$1/scenes"
}
world train 0 "$SCENES"
world heldout 1 "$HELDOUT"

for S in $SEEDS; do
  for V in A D; do
    R="$OUT/train_${V}_s$S"
    RUN_ARGS="epochs=$EPOCHS fit_args=${FIT_ARGS:-} config=$(cat configs/default.yaml "configs/ablation_$V.yaml" | sha256sum | cut -c1-12)"
    if [ -f "$R/checkpoints/last.ckpt" ]; then
      if [ "$(cat "$R/run_args.txt" 2>/dev/null)" != "$RUN_ARGS" ]; then
        echo "error: $R was trained with other settings ($(cat "$R/run_args.txt" 2>/dev/null || echo unknown)); use another OUT" >&2
        exit 1
      fi
      continue
    fi
    $PY -m lightning_trav fit --config configs/default.yaml --config "configs/ablation_$V.yaml" \
      --data.scenes_root "$OUT/train/scenes" \
      --seed_everything "$S" --trainer.max_epochs "$EPOCHS" --trainer.default_root_dir "$R" \
      --trainer.logger configs/logger_csv.yaml --trainer.logger.init_args.save_dir "$R" \
      --trainer.enable_progress_bar false ${FIT_EXTRA[@]+"${FIT_EXTRA[@]}"}
    echo "$RUN_ARGS" > "$R/run_args.txt"
  done
  $PY -m lightning_trav benchmark --scenes "$OUT/heldout/scenes" --split all --methods priors --no-figures \
    --model "A=$OUT/train_A_s$S/checkpoints/last.ckpt" --model "D=$OUT/train_D_s$S/checkpoints/last.ckpt" \
    --oracle-costmap "truth=$OUT/heldout/raw/truth/{scene}_cost.tif" --out "$OUT/benchmark_s$S"
done

$PY - "$OUT" $SEEDS <<'EOF'
import json, sys
import numpy as np
out, seeds = sys.argv[1], sys.argv[2:]
rows, agree, dfr = {}, {}, {}
for s in seeds:
    doc = json.load(open(f"{out}/benchmark_s{s}/table.json"))
    for rec in doc["methods"]:
        if rec["d_frechet_m_mean"] is not None:  # null: no route of this method succeeded
            dfr.setdefault(rec["method"], []).append(rec["d_frechet_m_mean"])
    for rec in doc["corridors"]["summary"]:
        rows.setdefault(rec["method"], []).append(rec)
    for rec in doc["oracle_agreement"]:
        agree.setdefault(rec["method"], []).append(rec)
print(f"Over {len(seeds)} training seed(s), held-out world:")
for m, recs in rows.items():
    line = (f"  {m:6s} T_dense {np.mean([r['t_dense_mean'] for r in recs]):.3f}  "
            f"T_sparse {np.mean([r['t_sparse_mean'] for r in recs]):.3f}  "
            f"Delta {np.mean([r['delta_mean'] for r in recs]):+.4f}")
    if len(recs) > 1:
        line += f" (seed std {np.std([r['delta_mean'] for r in recs], ddof=1):.4f})"
    print(line)
    if m != "A" and all(r.get("delta_vs_ref_mean") is not None for r in recs):
        v = np.array([r["delta_vs_ref_mean"] for r in recs])
        se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
        print(f"         Delta - Delta(A) per seed {' '.join(f'{x:+.4f}' for x in v)}: mean {v.mean():+.4f}"
              f" +- {se:.4f} (s.e. over seeds), larger than A in {(v > 0).sum()} of {len(v)} seeds")
for m, recs in agree.items():
    rho = " ".join("n/a" if r["spearman"] is None else f"{r['spearman']:.3f}" for r in recs)
    def mean(key):
        v = [r[key] for r in recs if r[key] is not None]
        return f"{np.mean(v):.3f}" if v else "n/a"
    print(f"  {m:6s} vs true cost: Spearman per seed {rho}, MAE {mean('mae')}, "
          f"mean cost on lethal cells {mean('cost_on_lethal')}")
for m, v in dfr.items():
    print(f"  {m:6s} route d_F {np.mean(v):.2f} m (mean over seeds; per seed {' '.join(f'{x:.1f}' for x in v)})")
EOF
