"""The levers table of docs/results.md from one or more scorings of a route_quality.sh folder.

    python benchmarks/levers_table.py runs/rq --bench benchmark benchmark_levers \
        --groups learned decoupled irl:0 [--seeds 0 1 2]

Every scoring of one OUT plans the same unseen queries with the same settings, so their rows.csv
pair up query by query; the baseline rows must agree between scorings (checked). A group is a
recipe trained per seed: ``learned`` (the default, methods ``s<seed>``, fits ``train_s<seed>``) or
a VARIANTS name (methods and fits ``<name>_s<seed>``). Printed: per group and seed d_F@1, d_F@K,
gap closed (geometric - method) / (geometric - oracle) at @1 and @K, Spearman with the true cost
(mean over scenes of oracle_agreement.csv) and the epoch ``fit`` selected (val d_F@1 per epoch);
then per group the means over seeds (s.e.) and the paired differences against geometric, priors
and the default, with the Wilcoxon p of the seed-averaged per-query values. All means are over the
queries every method of every scoring planned. The s.e. of a 16-drive mean of the per-query
difference to the priors (what val_dfrechet_m selects on) is printed last.
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import numpy as np

from lightning_trav.benchmark.stats import paired_wilcoxon

BASELINES = ("geometric", "priors", "geometric_insample", "truth")


def _method(group: str, seed: str) -> str:
    return f"s{seed}" if group == "learned" else f"{group}_s{seed}"


def _fit_dir(out: Path, group: str, seed: str) -> Path:
    return out / (f"train_s{seed}" if group == "learned" else f"{group}_s{seed}")


def _selected(run: Path) -> str:
    """'epoch (val d_F per epoch)' of a fit: best.txt's checkpoint and learning_curves.csv."""
    ck = run / "checkpoints"
    m = re.match(r"epoch=(\d+)", (ck / "best.txt").read_text().strip()) if (ck / "best.txt").is_file() else None
    curves = list(csv.DictReader(open(ck / "learning_curves.csv"))) if (ck / "learning_curves.csv").is_file() else []
    val = [f"{float(r['val_dfrechet_m']):.2f}" for r in curves if r.get("val_dfrechet_m")]
    return f"{m.group(1) if m else '?'} ({', '.join(val)})"


def _load(bench: Path) -> tuple[dict, dict]:
    """(per (scene, trajectory) -> method -> (d_F@1, d_F@K), method -> mean Spearman over scenes)."""
    per: dict = {}
    for r in csv.DictReader(open(bench / "rows.csv")):
        if r["status"] == "ok":
            per.setdefault((r["scene"], r["trajectory_id"]), {})[r["method"]] = (
                float(r["d_frechet_1_m"]), float(r["d_frechet_m"]))
    rho: dict = {}
    agree = bench / "oracle_agreement.csv"
    for r in csv.DictReader(open(agree)) if agree.is_file() else []:
        rho.setdefault(r["method"], []).append(float(r["spearman"]))
    return per, {m: float(np.mean(v)) for m, v in rho.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path, help="route_quality.sh's OUT")
    ap.add_argument("--bench", nargs="+", default=["benchmark"], help="scorings (folders under OUT)")
    ap.add_argument("--groups", nargs="+", required=True,
                    help="learned and/or VARIANTS names, NAME:S[,S] for fewer seeds than --seeds")
    ap.add_argument("--seeds", nargs="+", default=["0", "1", "2"])
    ap.add_argument("--default", default="learned",
                    help="the group the 'vs default' column pairs with (a VARIANTS name when OUT's own default "
                         "fits are of an older recipe)")
    ap.add_argument("--val-drives", type=int, default=16, help="drives per validation (default.yaml's val_routes)")
    a = ap.parse_args()

    per: dict = {}
    rho: dict = {}
    for name in a.bench:
        p, r = _load(a.out / name)
        for q, methods in p.items():
            have = per.setdefault(q, {})
            for m, v in methods.items():
                if m in have and m in BASELINES and not np.allclose(have[m], v):
                    raise SystemExit(f"error: {a.out / name}: baseline {m} differs from the first scoring on {q}")
                have.setdefault(m, v)
        for m, v in r.items():
            rho.setdefault(m, v)
    # "NAME" (every seed of --seeds) or "NAME:S[,S...]" (a screen on fewer seeds)
    seeds = {g.split(":")[0]: (g.split(":")[1].split(",") if ":" in g else a.seeds) for g in a.groups}
    learned = {g: [_method(g, s) for s in ss] for g, ss in seeds.items()}
    wanted = [*BASELINES[:2], "truth", *(m for ms in learned.values() for m in ms)]
    common = sorted(q for q, v in per.items() if all(m in v for m in wanted))
    arr = {m: np.array([per[q][m] for q in common]) for m in wanted}  # (n, 2)
    geo, ora = arr["geometric"].mean(0), arr["truth"].mean(0)

    def gap(m: str) -> np.ndarray:
        return (geo - arr[m].mean(0)) / (geo - ora)

    print(f"{len(common)} queries planned by every method of {', '.join(a.bench)}; seeds {' '.join(a.seeds)}\n")
    print("| recipe | seed | d_F@1 (m) | d_F@K (m) | gap closed @1 | @K | Spearman | "
          "selected epoch (val d_F@1 per epoch) |")
    print("|---|---|---|---|---|---|---|---|")
    for g, ms in learned.items():
        for s, m in zip(seeds[g], ms):
            d, gc = arr[m].mean(0), gap(m)
            print(f"| {g} | {s} | {d[0]:.2f} | {d[1]:.2f} | {gc[0]:.2f} | {gc[1]:.2f} | {rho.get(m, float('nan')):.3f} "
                  f"| {_selected(_fit_dir(a.out, g, s))} |")
    for m in ("priors", "geometric", "truth"):
        d, gc = arr[m].mean(0), gap(m)
        print(f"| {m} | - | {d[0]:.2f} | {d[1]:.2f} | {gc[0]:.2f} | {gc[1]:.2f} | {rho.get(m, float('nan')):.3f} | - |")

    def se(v: list[float]) -> float:
        return float(np.std(v, ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")

    print("\n| recipe | d_F@1 mean (s.e.) | d_F@K mean (s.e.) | gap @1 | gap @K | Spearman | "
          "vs geometric @1, @K: diff (p) | vs priors @1, @K | vs default @1, @K |")
    print("|---|---|---|---|---|---|---|---|---|")
    for g, ms in learned.items():
        cells = []
        for j in (0, 1):
            v = [float(arr[m][:, j].mean()) for m in ms]
            cells.append(f"{np.mean(v):.2f} ({se(v):.2f})")
        gc = np.mean([gap(m) for m in ms], axis=0)
        sp = np.mean([rho.get(m, np.nan) for m in ms])
        avg = np.mean([arr[m] for m in ms], axis=0)
        vs = []
        for ref in ("geometric", "priors", a.default):
            if ref == a.default and (g == a.default or a.default not in learned):
                vs.append("-")
                continue
            # against the default, on the same seeds (a screen is paired with its seeds' default fits)
            ref_arr = (np.mean([arr[_method(a.default, x)] for x in seeds[g]], axis=0) if ref == a.default
                       else arr[ref])
            vs.append(", ".join(
                f"{(avg[:, j] - ref_arr[:, j]).mean():+.2f} ({paired_wilcoxon(avg[:, j], ref_arr[:, j]):.2g})"
                for j in (0, 1)))
        print(f"| {g} | {cells[0]} | {cells[1]} | {gc[0]:.2f} | {gc[1]:.2f} | {sp:.3f} | {' | '.join(vs)} |")

    print(f"\ns.e. of a {a.val_drives}-drive mean of the per-query d_F@1 difference to the priors "
          "(std / sqrt(n)), per group:")
    for g, ms in learned.items():
        sd = [float(np.std(arr[m][:, 0] - arr["priors"][:, 0], ddof=1)) for m in ms]
        print(f"  {g}: {np.mean(sd) / np.sqrt(a.val_drives):.2f} m (std of the difference {np.mean(sd):.2f} m; "
              f"of d_F@1 itself {np.mean([np.std(arr[m][:, 0], ddof=1) for m in ms]):.2f} m)")


if __name__ == "__main__":
    main()
