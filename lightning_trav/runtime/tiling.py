"""The tile and overlap a whole-scene inference runs at: one rule for the benchmark and the robot (no torch)."""

from __future__ import annotations

from lightning_trav import InputError

MAX_DEFAULT_OVERLAP = 64  # cells: seams blend over this much at most, whatever the tile


def tile_and_overlap(model_tile: int, fixed_tile: bool, tile: int | None = None, overlap: int | None = None,
                     source: str = "model") -> tuple[int, int]:
    """(tile, overlap) in LiDAR cells of a whole-scene inference.

    The model's tile unless ``tile`` is asked for (a fixed-tile model accepts only its own), and
    ``min(64, tile // 4)`` cells of overlap unless ``overlap`` is.

    The benchmark and ``deploy.onboard`` both call this, so a model's costmap is the same array
    in both (tiles blend at their seams, so another overlap gives other values there).
    """
    if fixed_tile and tile is not None and int(tile) != int(model_tile):
        raise InputError(f"{source}: model is fixed to {model_tile}x{model_tile} tiles; --tile {tile} is not possible")
    t = int(model_tile) if (fixed_tile or tile is None) else int(tile)
    ov = min(MAX_DEFAULT_OVERLAP, t // 4) if overlap is None else int(overlap)
    return t, ov
