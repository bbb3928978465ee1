"""Tiled inference over a whole operating area with blended seams and bounded memory (no torch).

The same function serves training-time prediction and the benchmark (torch ``run_fn``) and the
robot (onnxruntime ``run_fn``), so a map is stitched identically everywhere.

How it works, per axis of the LiDAR grid (``n`` cells, tile ``T``, overlap ``o``):

* the area fits in one tile -> one tile; when the encoder does not need a fixed size, the tile
  shrinks to the area rounded up to ``multiple`` (the model's stride) and the pad is mirrored;
* otherwise the area is extended by ``o // 2`` mirrored cells on both sides (so that real border
  cells are never only seen at a tile edge), tiles step by ``T - o`` and the last one is pushed
  back to end on the extended border; without a fixed tile, ``T`` is first shortened to the
  least length (a multiple of the stride) that covers the axis with as many tiles as ``T``
  needs (``balanced_tile``), so the last tile does not recompute most of its neighbour: at
  4096 cells, tile 512 and overlap 64 that is 10 tiles of 476 per axis instead of 10 of 512
  (26 % fewer cells computed);
* each tile's prediction is multiplied by a separable window (zero on the outer ``o // 4``
  cells of each end, whose context the tile cuts, then a raised-cosine ramp; the ramps of
  neighbouring tiles sum to 1) and accumulated into an (H, W) float32 sum and weight, so memory
  is two maps plus one tile, whatever the area.

Mirroring is *symmetric* (the edge cell is repeated: cell -1 -> cell 0), the only mirror that
maps imagery pixels and LiDAR cells consistently when imagery is ``image_scale`` times finer.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lightning_trav import InputError

RunFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def round_up(n: int, multiple: int) -> int:
    """Smallest multiple of ``multiple`` >= n."""
    return -(-int(n) // int(multiple)) * int(multiple)


def symmetric_index(idx: np.ndarray, n: int) -> np.ndarray:
    """Map possibly out-of-range indices into [0, n) by symmetric mirroring (edge repeated)."""
    period = 2 * n
    m = np.mod(idx, period)
    return np.where(m < n, m, period - 1 - m)


def tile_starts(n: int, tile: int, overlap: int) -> list[int]:
    """Start offsets (may be negative: mirrored margin) of the tiles covering [0, n) on one axis."""
    if n <= tile:
        return [0]
    margin = overlap // 2
    lo, hi = -margin, n + margin
    stride = tile - overlap
    starts = list(range(lo, hi - tile, stride))
    starts.append(hi - tile)
    return starts


def balanced_tile(n: int, tile: int, overlap: int, multiple: int) -> int:
    """Shortest tile length (a multiple of ``multiple``, at most ``tile``) covering ``n`` cells in as few tiles.

    ``k`` tiles of length ``t`` stepping by ``t - overlap`` cover the extended axis (``n`` plus
    ``overlap // 2`` mirrored cells at each end) when ``k t - (k - 1) overlap`` reaches it; ``k`` is
    the count ``tile`` itself needs (``tile_starts``).
    """
    if n <= tile:
        return tile
    k = len(tile_starts(n, tile, overlap))
    extended = n + 2 * (overlap // 2)
    t = round_up(-(-(extended + (k - 1) * overlap) // k), multiple)
    return t if overlap < t <= tile else tile


def blend_window(tile: int, overlap: int, single: bool) -> np.ndarray:
    """1-D weights of one tile over its ``overlap``-long ends.

    Zero on the outer quarter (the cells whose receptive field the tile cuts worst), then a
    raised-cosine ramp to 1.

    Neighbouring tiles overlap by ``overlap`` cells, so one tile's ramp down and the next one's
    ramp up sum to 1 there; every cell of the area keeps a positive total weight because the
    mirrored margin (``overlap // 2``) is wider than the zero zone (``overlap // 4``).
    """
    if single or overlap <= 0:
        return np.ones(tile, np.float32)
    zero = overlap // 4
    ramp = overlap - 2 * zero
    i = np.arange(tile, dtype=np.float64) - zero
    up = np.where(i < 0, 0.0, 0.5 - 0.5 * np.cos(np.pi * np.clip((i + 0.5) / ramp, 0.0, 1.0)))
    return np.minimum(up, up[::-1]).astype(np.float32)


def crop_mirrored(arr: np.ndarray, r0: int, c0: int, h: int, w: int) -> np.ndarray:
    """(C, h, w) window of a (C, H, W) array at (r0, c0); out-of-range cells are mirrored."""
    _, H, W = arr.shape
    if r0 >= 0 and c0 >= 0 and r0 + h <= H and c0 + w <= W:
        return arr[:, r0 : r0 + h, c0 : c0 + w]
    rows = symmetric_index(np.arange(r0, r0 + h), H)
    cols = symmetric_index(np.arange(c0, c0 + w), W)
    return arr[:, rows[:, None], cols[None, :]]


def _as_float(tile: np.ndarray) -> np.ndarray:
    """float32 copy of a tile.

    uint8 imagery is scaled to [0, 1] here so callers need not hold the whole area as float (4x the memory).
    """
    if tile.dtype == np.uint8:
        return tile.astype(np.float32) / np.float32(255.0)
    return np.ascontiguousarray(tile, dtype=np.float32)


def _run_tile(run_fn: RunFn, image: np.ndarray, lidar: np.ndarray, r0: int, c0: int, h: int, w: int,
              s: int) -> np.ndarray:
    img = _as_float(crop_mirrored(image, r0 * s, c0 * s, h * s, w * s))[None]
    lid = _as_float(crop_mirrored(lidar, r0, c0, h, w))[None]
    out = np.asarray(run_fn(img, lid), dtype=np.float32)
    if out.size != h * w:
        raise ValueError(f"run_fn returned shape {out.shape} for a {h}x{w} tile (expected (1, 1, {h}, {w}))")
    return out.reshape(h, w)


def tiled_predict(
    run_fn: RunFn,
    image: np.ndarray,
    lidar: np.ndarray,
    image_scale: int,
    tile: int = 512,
    overlap: int = 64,
    fixed_tile: bool = False,
    multiple: int = 16,
    progress: bool = False,
) -> np.ndarray:
    """Traversability (H, W) float32 of a whole area, predicted tile by tile with blended seams.

    ``image`` is (3, H*image_scale, W*image_scale) float32 in [0, 1] (or uint8, scaled per tile),
    ``lidar`` is (C, H, W) float32; ``run_fn(image_tile (1,3,h*s,w*s), lidar_tile (1,C,h,w))``
    returns (1, 1, h, w). With ``fixed_tile`` every call gets exactly ``tile`` x ``tile`` cells
    (encoders such as DINOv3 with RoPE exported at one size); otherwise ``tile`` is rounded down
    to ``multiple``, each axis longer than it is cut into the fewest tiles of the shortest length
    that covers it (``balanced_tile``), and a small area is run once, padded up to ``multiple``.
    """
    if lidar.ndim != 3 or image.ndim != 3 or image.shape[0] != 3:
        raise InputError(f"tiled_predict: expected image (3, Hi, Wi) and lidar (C, H, W), "
                         f"got {image.shape} and {lidar.shape}")
    _, H, W = lidar.shape
    s = int(image_scale)
    if image.shape[1:] != (H * s, W * s):
        raise InputError(
            f"tiled_predict: imagery {image.shape[1:]} is not image_scale={s} times the LiDAR grid {(H, W)}"
        )
    tile = int(tile) if fixed_tile else max(int(multiple), int(tile) // int(multiple) * int(multiple))
    overlap = int(overlap)
    if not 0 <= overlap < tile:
        raise InputError(f"tiled_predict: overlap {overlap} must be in [0, tile={tile})")

    # Per axis: tile length, starts and window. Without a fixed tile, an axis that fits in one
    # tile gets a shorter tile (the area rounded up to the stride): less compute, same result;
    # a longer axis gets the fewest tiles of the shortest length that covers it.
    axes = []
    for n in (H, W):
        if fixed_tile:
            t = tile
        else:
            t = balanced_tile(n, tile, overlap, multiple) if n > tile else min(tile, round_up(n, multiple))
        starts = tile_starts(n, t, overlap)
        axes.append((t, starts, blend_window(t, overlap, single=len(starts) == 1)))
    (th, rstarts, wr), (tw, cstarts, wc) = axes

    if len(rstarts) == 1 and len(cstarts) == 1:  # fast path: one call, no accumulation
        return _run_tile(run_fn, image, lidar, 0, 0, th, tw, s)[:H, :W].copy()

    acc = np.zeros((H, W), np.float32)
    wsum = np.zeros((H, W), np.float32)
    window = wr[:, None] * wc[None, :]
    jobs = [(r0, c0) for r0 in rstarts for c0 in cstarts]
    if progress:
        from tqdm import tqdm

        jobs = tqdm(jobs, desc="tiles", unit="tile")
    for r0, c0 in jobs:
        pred = _run_tile(run_fn, image, lidar, r0, c0, th, tw, s)
        # Intersection of the tile with the real area.
        ra, rb = max(r0, 0), min(r0 + th, H)
        ca, cb = max(c0, 0), min(c0 + tw, W)
        if ra >= rb or ca >= cb:
            continue
        sl = (slice(ra - r0, rb - r0), slice(ca - c0, cb - c0))
        wt = window[sl]
        acc[ra:rb, ca:cb] += pred[sl] * wt
        wsum[ra:rb, ca:cb] += wt
    np.divide(acc, wsum, out=acc)
    return acc
