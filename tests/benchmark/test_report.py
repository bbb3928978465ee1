"""The benchmark's table explains its columns, and every figure says which d_F it plots."""

from __future__ import annotations

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.benchmark import report
from lightning_trav.benchmark.protocol import TrajectoryResult
from lightning_trav.benchmark.stats import summarize
from lightning_trav.geo.grid import SceneGrid

GRID = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_040.0, 1.0, 40, 40)


def _rows() -> list[TrajectoryResult]:
    routes = [np.array([[5, 5], [5, 20], [30, 30]]), np.array([[5, 5], [20, 5], [30, 30]])]
    out = []
    for m, d in (("geometric", [3.0, 4.0]), ("learned", [2.0, 5.0])):
        for i, v in enumerate(d):
            out.append(TrajectoryResult("s", f"t{i}", m, "ok", d_frechet_m=v, d_frechet_1_m=v + 1, r_cost=1.0,
                                        r_dist=1.1, chosen_index=1, n_candidates=2, n_distinct=1,
                                        candidates=routes, candidate_d_frechet_m=[v + 1, v]))
    return out


def test_every_column_has_a_legend_entry() -> None:
    rows = _rows()
    summary, best = summarize(rows, {"geometric": "baseline", "learned": "learned"})
    md = report.summary_markdown(summary, best, best_1=best)
    header = next(line for line in md.splitlines() if line.startswith("| method"))
    columns = [c.strip() for c in header.strip("|").split("|")]
    legend = md.split("Columns (", 1)[1]
    assert [c for c in columns if f"**{c}**" not in legend] == []
    assert "**±**: the standard deviation" in legend  # the table's ± is a std (stats._mean_std), not a s.e.
    ref_row = next(line for line in md.splitlines() if line.startswith("| geometric"))
    assert [c.strip() for c in ref_row.split("|")].count("ref") == 4  # win and p of both figures


@pytest.fixture
def saved_figures(monkeypatch) -> list:
    """The figures the report would save (not written, kept open to read their titles)."""
    figs = []
    monkeypatch.setattr(report, "save_png", lambda fig, path, dpi=110: figs.append(fig) or path)
    return figs


def _texts(fig) -> list[str]:
    return [t for t in [fig._suptitle.get_text() if fig._suptitle else "", *(ax.get_title() for ax in fig.axes)] if t]


def test_d_frechet_figure_names_each_d_f(saved_figures, tmp_path) -> None:
    report.plot_d_frechet(tmp_path / "d.png", _rows(), ["geometric", "learned"])
    (fig,) = saved_figures
    titles = [ax.get_title() for ax in fig.axes]
    assert any("d_F@1" in t and "best" in t for t in titles) and any("d_F@K" in t and "closest of K" in t
                                                                     for t in titles)
    assert not any("chosen route" in t for t in _texts(fig))
    # each panel plots the figure its title names: d_F@1 is d_F@K + 1 here
    by_title = {ax.get_title()[:5]: np.concatenate([c.get_offsets()[:, 1] for c in ax.collections]) for ax in fig.axes}
    assert sorted(by_title["d_F@1"]) == [3.0, 4.0, 5.0, 6.0] and sorted(by_title["d_F@K"]) == [2.0, 3.0, 4.0, 5.0]


def test_scene_figure_names_each_route(saved_figures, tmp_path) -> None:
    report.plot_scene(tmp_path / "s.png", "s", GRID, {"geometric": np.zeros((40, 40)), "learned": np.ones((40, 40))},
                      [{"xy": np.array([[500_005.0, 4_900_035.0], [500_030.0, 4_900_010.0]])}], _rows())
    (fig,) = saved_figures
    text = " ".join(_texts(fig))
    assert "d_F@1" in text and "d_F@K" in text and "chosen route" not in text


def test_the_table_shows_the_gap_closed_computed_from_the_rows() -> None:
    """d_F@K means: geometric 3.5, learned 2.5, truth 1.5 m -> learned closes 50 % of the gap; d_F@1 (+1 m) alike."""
    d = {"geometric": [3.0, 4.0], "learned": [2.0, 3.0], "truth": [1.0, 2.0]}
    rows = [TrajectoryResult("s", f"t{i}", m, "ok", d_frechet_m=v, d_frechet_1_m=v + 1)
            for m, vs in d.items() for i, v in enumerate(vs)]
    summary, best = summarize(rows, {"geometric": "baseline", "learned": "learned", "truth": "oracle"})
    md = report.summary_markdown(summary, best, best_1=best)
    lines = md.splitlines()
    header = [c.strip() for c in next(ln for ln in lines if ln.startswith("| method")).strip("|").split("|")]
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")]
             for ln in lines if ln.startswith("| ") and not ln.startswith("| method")}
    gap1, gapk = header.index("gap@1"), header.index("gap@K")
    assert [cells[m][gap1] for m in d] == ["0 %", "50 %", "100 %"]
    assert [cells[m][gapk] for m in d] == ["0 %", "50 %", "100 %"]
