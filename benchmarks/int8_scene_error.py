"""The int8 copy's error against fp32 on prepared scenes (what the robot sees), beside its time per tile.

The export gate measures the int8 error on random [0, 1] inputs; real LiDAR stacks hold heights in
metres beside 0-1 masks. This runs ``onboard``'s tiled inference (``predict_scene``) with both models
on every scene of ``--scenes`` (``onnx_validate.scene_errors``, what ``export --check-scenes`` gates on)
and prints, per scene, max / mean / p99.9 of |T_int8 - T_fp32|, then
both models' CPU time on one ``--tile``^2 tile (T only, 2 intra-op threads, best of 3).

    .venv/bin/python benchmarks/int8_scene_error.py --model m.onnx [--int8 m.int8.onnx] --scenes SCENES

2026-12-20, the default network trained 3 epochs (route_quality.sh world, decoupled_w0 s0), the 4
unseen scenes: every op quantised max 0.60 / mean 0.047; Conv only with the LiDAR stem in float
(export since then) max 0.042 / mean 1.1e-3; 512^2 tile 0.34 / 0.45 / 1.02 CPU s (int8 all ops /
int8 now / fp32).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lightning_trav.runtime.session import MAP_OUTPUTS, ModelSession  # noqa: E402


def tile_cpu_s(session: ModelSession, tile: int, repeat: int = 3) -> float:
    """Best CPU seconds (all threads) of one tile of random inputs, after a warm-up."""
    rng = np.random.default_rng(0)
    s, n = session.meta.image_scale, len(session.meta.lidar_channels)
    image = rng.random((1, 3, tile * s, tile * s), dtype=np.float32)
    lidar = rng.random((1, n, tile, tile), dtype=np.float32)
    session.traversability(image, lidar)
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        session.traversability(image, lidar)
        best = min(best, time.process_time() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    from lightning_trav_export.onnx_validate import scene_errors

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, required=True, help="the fp32 ONNX written by export")
    ap.add_argument("--int8", type=Path, default=None, help="its int8 copy (default: <model>.int8.onnx)")
    ap.add_argument("--scenes", type=Path, required=True, help="prepared scenes root (one folder per scene)")
    ap.add_argument("--tile", type=int, default=512)
    a = ap.parse_args(argv)
    q_path = a.int8 or a.model.with_name(a.model.stem + ".int8.onnx")
    per = scene_errors(a.model, q_path, a.scenes)  # the export gate's own measure (export --check-scenes)
    print(f"{q_path.name} vs {a.model.name} on {len(per)} scenes of {a.scenes}")
    print(f"  {'scene':<14s} {'max':>8s} {'mean':>9s} {'p99.9':>8s}")
    for name, e_max, e_mean, e_p in per:
        print(f"  {name:<14s} {e_max:8.4f} {e_mean:9.2e} {e_p:8.4f}")
    print(f"  {'all':<14s} {max(e[1] for e in per):8.4f} {float(np.mean([e[2] for e in per])):9.2e}")
    fp32, q = ModelSession(a.model, outputs=MAP_OUTPUTS), ModelSession(q_path, outputs=MAP_OUTPUTS)
    tq, tf = tile_cpu_s(q, a.tile), tile_cpu_s(fp32, a.tile)
    print(f"one {a.tile}^2 T-only tile: int8 {tq:.2f} CPU s, fp32 {tf:.2f} CPU s ({tf / tq:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
