"""Agreement of each costmap with a known true cost (``--oracle-costmap``, e.g. synthetic truth).

Human routes only test a costmap where people drove; the synthetic world also knows the cost
everywhere else. Per scene and method: mean absolute error and Spearman rank correlation with
the oracle over the cells both define where the oracle is passable (lethal cells are scored
apart: the mean cost the method gives them).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import spearmanr

from lightning_trav.planning.costs import LETHAL

AGREEMENT_COLUMNS = ("scene", "method", "oracle", "n_cells", "mae", "spearman", "cost_on_lethal")


def agreement(cost: np.ndarray, truth: np.ndarray, lethal: float = LETHAL) -> dict:
    """MAE and Spearman rho of ``cost`` vs ``truth`` on passable cells; mean cost on lethal ones."""
    both = np.isfinite(cost) & np.isfinite(truth)
    ok = both & (truth < lethal)
    dead = both & (truth >= lethal)
    n = int(ok.sum())
    rho = math.nan
    if n >= 3 and np.ptp(cost[ok]) > 0 and np.ptp(truth[ok]) > 0:
        rho = float(spearmanr(cost[ok], truth[ok]).statistic)
    return {
        "n_cells": n,
        "mae": float(np.abs(cost[ok] - truth[ok]).mean()) if n else math.nan,
        "spearman": rho,
        "cost_on_lethal": float(cost[dead].mean()) if dead.any() else math.nan,
    }


def agreement_rows(scene: str, costmaps: dict[str, np.ndarray], oracles: list[str]) -> list[dict]:
    """One AGREEMENT_COLUMNS record per (method, oracle) of a scene; oracles are not scored."""
    rows = []
    for o in oracles:
        for m, c in costmaps.items():
            if m not in oracles:
                rows.append({"scene": scene, "method": m, "oracle": o, **agreement(c, costmaps[o])})
    return rows


def agreement_summary(rows: list[dict]) -> list[dict]:
    """Per (method, oracle): the scene means of MAE, Spearman and cost on lethal cells."""
    out = []
    for key in dict.fromkeys((r["method"], r["oracle"]) for r in rows):
        mine = [r for r in rows if (r["method"], r["oracle"]) == key]
        rec = {"method": key[0], "oracle": key[1], "n_scenes": len(mine)}
        for k in ("mae", "spearman", "cost_on_lethal"):
            v = [r[k] for r in mine if math.isfinite(r[k])]
            rec[k] = float(np.mean(v)) if v else math.nan
        out.append(rec)
    return out


def agreement_markdown(summary: list[dict]) -> str:
    """The summary as a Markdown table (empty string without an oracle)."""
    if not summary:
        return ""
    lines = ["Agreement with the true cost (passable cells; mean over scenes)", "",
             "| method | oracle | scenes | MAE | Spearman | mean cost on lethal cells |", "|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['method']} | {s['oracle']} | {s['n_scenes']} | {s['mae']:.3f} | {s['spearman']:.3f} | "
                     f"{s['cost_on_lethal']:.3f} |")
    return "\n".join(lines) + "\n"
