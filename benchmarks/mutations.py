"""Mutation check: plant plausible bugs one at a time in a temporary copy and see which tests catch them.

    python benchmarks/mutations.py [--only NAME ...] [--python PATH] [--threads N] [--list] [--keep]

The project is copied once to a temporary folder (the real tree is never edited); for each
mutation one exact piece of source text is replaced, the test files named for it run there
(``pytest -x``, the default selection: slow tests excluded, as ``make test`` runs them) with
the project's interpreter, and the file is restored. A mutation is *caught* when those tests
fail, *survived* when they pass. A baseline run of all the named files on the unmutated copy
comes first: a table is only meaningful when it passes. The anchor text of every mutation
must occur exactly once in its file; if the code moved on, the row says ``anchor missing``
(update the anchor, do not drop the row).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INSTALLED_AS = {"lightning_trav_export": "export", "lightning_trav_deploy": "deploy"}
IGNORE = shutil.ignore_patterns(".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", "*.egg-info",
                                "runs", "demo_out", "lightning_logs", "wandb", "shared")


@dataclass(frozen=True)
class Mutation:
    """One planted bug: replace ``old`` (exactly once) by ``new`` in ``path``; ``tests`` should fail."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


MUTATIONS = [
    Mutation("export-bgr", "export/onnx_export.py",
             "out = self.net(image, lidar, start, goal)", "out = self.net(image.flip(1), lidar, start, goal)",
             ("tests/export/test_export.py",), "exported graph feeds the network BGR instead of RGB"),
    Mutation("export-zero-image", "export/onnx_export.py",
             "out = self.net(image, lidar, start, goal)", "out = self.net(torch.zeros_like(image), lidar, start, goal)",
             ("tests/export/test_export.py",), "exported graph feeds the network zeros instead of imagery"),
    Mutation("export-example-zero-image", "export/onnx_validate.py",
             "image = torch.rand(1, 3, h * s, w * s, generator=g)", "image = torch.zeros(1, 3, h * s, w * s)",
             ("tests/export/test_export.py",), "example inputs (export, parity check) carry zeros as imagery"),
    Mutation("replan-obstacle-cells", "deploy/replanner.py",
             "radius[ok] / self.res_m", "radius[ok]",
             ("tests/deploy/test_replan.py",), "obstacle radius taken as cells instead of metres"),
    Mutation("replan-snap-cells", "deploy/replanner.py",
             "self.snap_cells = self.settings.snap_radius_m / self.res_m",
             "self.snap_cells = self.settings.snap_radius_m",
             ("tests/deploy/test_replan.py",), "snap radius taken as cells instead of metres"),
    Mutation("replan-spacing-cells", "deploy/replanner.py",
             "route_waypoints(p.cells, self.grid, self.spacing_m, self.utm_crs, cost=",
             "route_waypoints(p.cells, self.grid, self.spacing_m * self.res_m, self.utm_crs, cost=",
             ("tests/deploy/test_replan.py",), "waypoint spacing taken as cells instead of metres"),
    Mutation("waypoints-no-line-of-sight", "deploy/replanner.py",
             "self.utm_crs, cost=self.cost,", "self.utm_crs, cost=None,",
             ("tests/deploy/test_waypoints_safety.py",),
             "waypoints resampled without the costmap: chords cut lethal corners"),
    Mutation("line-of-sight-no-corners", "lightning_trav/planning/line_of_sight.py",
             "for rr in (math.floor(r - TOUCH_EPS), math.floor(r + TOUCH_EPS)):",
             "for rr in (math.floor(r), math.floor(r)):",
             ("tests/deploy/test_waypoints_safety.py",),
             "a segment along a grid line or through a corner misses cells"),
    Mutation("traces-standing-in-median", "lightning_trav/data/raw/trace_filter.py",
             "moving = ~(still | drop)", "moving = np.ones_like(still)",
             ("tests/data/test_trace_filter.py",), "standing time counted in the moving median speed"),
    Mutation("traces-too-fast-unchecked", "lightning_trav/data/raw/trace_filter.py",
             "if med > cfg.max_vehicle_speed:", "if med > 10 * cfg.max_vehicle_speed:",
             ("tests/data/test_trace_filter.py",), "too-fast (not a ground vehicle) branch never taken"),
    Mutation("crs-always-north", "lightning_trav/geo/crs.py",
             "return zone, lat >= 0", "return zone, True",
             ("tests/geo/test_crs.py", "tests/data/test_prepare.py"), "always the northern UTM zone"),
    Mutation("learned-imagery-flipped-ns", "lightning_trav/benchmark/learned.py",
             "        return scene.rgb\n", "        return scene.rgb[:, ::-1]\n",
             ("tests/benchmark/test_learned.py",), "benchmark feeds the learned model imagery flipped north-south"),
    Mutation("onboard-imagery-bgr", "deploy/imagery.py",
             "    if img_factor == image_scale:\n        return rgb\n",
             "    if img_factor == image_scale:\n        return rgb[::-1]\n",
             ("tests/export/test_export_to_onboard.py",), "onboard feeds the ONNX model BGR imagery"),
    Mutation("goal-leaks-into-T", "lightning_trav/models/network.py",
             "f = self.refine(self.film(self.lidar.pool(lidar_full), img))",
             "f = self.refine(self.film(self.lidar.pool(lidar_full), img if goal is None else "
             "img + nn.functional.avg_pool2d(goal, self.fusion_stride)))",
             ("tests/models/test_network.py",), "goal heatmap leaks into T through the imagery/FiLM branch"),
    Mutation("frechet-last-diagonal", "lightning_trav/planning/frechet_distance.py",
             "for s in range(1, n + m - 1):", "for s in range(1, n + m - 2):",
             ("tests/planning/test_frechet.py",), "Frechet sweep stops one anti-diagonal early"),
    Mutation("frechet-reference-off-by-one", "lightning_trav/planning/frechet_distance.py",
             "    return ca[n - 1][m - 1]", "    return ca[n - 1][max(m - 2, 0)]",
             ("tests/planning/test_frechet.py",), "the module's reference DP reads one column short"),
    Mutation("edge-cost-diagonal", "lightning_trav/planning/grid_search.py",
             "_STEP = np.array([math.sqrt(2.0), 1.0, math.sqrt(2.0), 1.0, 1.0, math.sqrt(2.0), 1.0, math.sqrt(2.0)])",
             "_STEP = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])",
             ("tests/planning/test_grid_search.py",), "diagonal edges cost 1 step instead of sqrt(2)"),
    Mutation("route-cost-diagonal", "lightning_trav/planning/path.py",
             "step = np.where(d.sum(axis=1) == 2, SQRT2, 1.0)", "step = np.where(d.sum(axis=1) == 2, 1.0, 1.0)",
             ("tests/planning/test_grid_search.py",), "route objective counts diagonal steps as 1"),
    Mutation("planner-lethal-passable", "lightning_trav/planning/path.py",
             "w[~(w < lethal)] = np.inf", "w[np.isnan(w)] = np.inf",
             ("tests/deploy/test_onboard.py",), "lethal cells (cost 1) treated as passable by every planner"),
    Mutation("anchor-pulls-tracks-down", "lightning_trav/losses/trav_loss.py",
             "masked_mse(trav, torch.full_like(trav, TRACK_TARGET), track)",
             "masked_mse(trav, torch.full_like(trav, 1.0 - TRACK_TARGET), track)",
             ("tests/trainers/test_learning.py",), "OSM-track anchor pulls T towards 0 instead of 1"),
]


def default_python() -> str:
    """The project venv's interpreter when there is one, else this interpreter."""
    venv = ROOT / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def run_tests(python: str, copy: Path, tests: list[str], threads: int = 0) -> tuple[int, float, str]:
    """Pytest -x on ``tests`` inside ``copy``; (exit code, seconds, first failing test or last line)."""
    env = {**os.environ, "PYTHONPATH": str(copy), "PYTHONDONTWRITEBYTECODE": "1"}
    if threads > 0:  # speed only: OpenMP spin-waits make torch ~10x slower on a shared, busy CPU
        env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(threads)
    cmd = [python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--no-header", *tests]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    failed = [ln.split(" ", 1)[1].split(" - ")[0] for ln in lines if ln.startswith(("FAILED ", "ERROR "))]
    return proc.returncode, time.perf_counter() - t0, failed[0] if failed else (lines[-1] if lines else "")


def main(argv: list[str] | None = None) -> int:
    """Run the mutations; print the caught/survived table; exit 1 when any survived."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="mutation names to run (default: all)")
    ap.add_argument("--python", default=default_python(), help="interpreter with the project's dependencies")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--threads", type=int, default=1, help="OMP/MKL threads of each test run (0: library default)")
    args = ap.parse_args(argv)
    muts = [m for m in MUTATIONS if not args.only or m.name in args.only]
    if args.list:
        for m in muts:
            print(f"{m.name:30s} {m.path:45s} {m.what}")
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="lt_mutations_"))
    copy = tmp / "project"
    shutil.copytree(ROOT, copy, ignore=IGNORE, symlinks=True)
    # export/ and deploy/ are installed under these names (pyproject package-dir): links in the copy
    # put the copy's folders first on the path, ahead of the editable install's mapping to ROOT
    for name, folder in INSTALLED_AS.items():
        (copy / name).symlink_to(copy / folder, target_is_directory=True)
    print(f"copy: {copy}  python: {args.python}", flush=True)
    probe = ("import lightning_trav as c, lightning_trav_deploy as d, lightning_trav_export as e; "
             "print(c.__file__, d.__file__, e.__file__)")
    check = subprocess.run([args.python, "-c", probe], cwd=copy,
                           env={**os.environ, "PYTHONPATH": str(copy)}, capture_output=True, text=True, check=False)
    if not all(f.startswith(str(copy)) for f in check.stdout.split()) or not check.stdout.strip():
        print(f"error: {args.python} does not import lightning_trav from the copy ({check.stdout.strip()}"
              f"{check.stderr.strip()[-200:]})", file=sys.stderr)
        return 2
    rows = []
    try:
        if not args.no_baseline:
            files = sorted({t for m in muts for t in m.tests})
            rc, sec, last = run_tests(args.python, copy, files, args.threads)
            print(f"baseline (unmutated, {len(files)} files): {'pass' if rc == 0 else 'FAIL'} in {sec:.0f} s: {last}",
                  flush=True)
            if rc != 0:
                print("error: the unmutated tests fail; a mutation table would mean nothing", file=sys.stderr)
                return 2
        for m in muts:
            target = copy / m.path
            original = target.read_text()
            n = original.count(m.old)
            if n != 1 or m.old == m.new:
                rows.append((m, "anchor missing" if n == 0 or m.old == m.new else f"anchor x{n}", 0.0, ""))
                print(f"{m.name}: {rows[-1][1]}", flush=True)
                continue
            target.write_text(original.replace(m.old, m.new))
            try:
                rc, sec, first = run_tests(args.python, copy, list(m.tests), args.threads)
            finally:
                target.write_text(original)
            result = "survived" if rc == 0 else "caught" if rc == 1 else f"caught (pytest exit {rc})"
            rows.append((m, result, sec, first if rc else ""))
            print(f"{m.name}: {result} in {sec:.0f} s {first}", flush=True)
    finally:
        if args.keep:
            print(f"kept {copy}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print()
    print("| mutation | where | planted bug | result | s | first failing test |")
    print("|---|---|---|---|---|---|")
    for m, result, sec, first in rows:
        print(f"| {m.name} | {m.path} | {m.what} | {result} | {sec:.0f} | {first} |")
    caught = sum(r[1].startswith("caught") for r in rows)
    print(f"\n{caught}/{len(rows)} caught")
    return 0 if caught == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
