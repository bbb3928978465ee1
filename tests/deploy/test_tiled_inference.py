"""Tiled inference: tiled and whole-image predictions agree away from borders; shapes; bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import uniform_filter

from lightning_trav import InputError
from lightning_trav.inference import balanced_tile, blend_window, tile_starts, tiled_predict
from lightning_trav.runtime.session import ModelSession


def box_model(s: int, radius: int):
    """A local 'network' with a (2*radius+1)-cell receptive field and a stride-``s`` imagery input."""

    def run(img: np.ndarray, lid: np.ndarray) -> np.ndarray:
        h, w = lid.shape[2:]
        x = lid[0].mean(0) + img[0].reshape(3, h, s, w, s).mean((0, 2, 4))
        return np.tanh(uniform_filter(x, 2 * radius + 1, mode="nearest"))[None, None]

    return run


def test_window_partition_of_unity() -> None:
    t, o = 64, 16
    w = blend_window(t, o, single=False)
    assert w.min() == 0.0 and w.max() == 1.0 and np.all(w[o // 4 : -(o // 4)] > 0)
    total = np.zeros(t + (t - o))
    total[:t] += w
    total[t - o :] += w
    assert np.allclose(total[o : t], 1.0)  # the overlap of two neighbours sums to 1
    assert tile_starts(50, 64, 16) == [0]
    starts = tile_starts(150, 64, 16)
    assert starts[0] == -8 and starts[-1] == 150 + 8 - 64 and np.all(np.diff(starts) <= 48)


@pytest.mark.parametrize("fixed", [False, True])
def test_tiled_matches_whole_image_away_from_borders(fixed: bool) -> None:
    rng = np.random.default_rng(0)
    s, h, w = 2, 150, 203
    image = rng.random((3, h * s, w * s), dtype=np.float32)
    lidar = rng.random((8, h, w), dtype=np.float32)
    run = box_model(s, radius=3)
    whole = run(image[None], lidar[None])[0, 0]
    tiled = tiled_predict(run, image, lidar, s, tile=64, overlap=32, fixed_tile=fixed, multiple=16)
    assert tiled.shape == (h, w) and tiled.dtype == np.float32
    m = 8  # away from the map borders (where the whole-image run pads differently)
    assert np.abs(tiled - whole)[m:-m, m:-m].max() < 1e-3
    assert np.isfinite(tiled).all()


def test_fixed_tile_is_always_called_at_the_tile_size() -> None:
    seen = set()

    def run(img, lid):
        seen.add((img.shape, lid.shape))
        return np.zeros((1, 1, *lid.shape[2:]), np.float32)

    tiled_predict(
        run,
        np.zeros((3, 40, 300), np.uint8),
        np.zeros((8, 20, 150), np.float32),
        2,
        tile=32,
        overlap=8,
        fixed_tile=True,
    )
    assert seen == {((1, 3, 64, 64), (1, 8, 32, 32))}
    seen.clear()
    tiled_predict(
        run, np.zeros((3, 40, 60), np.uint8), np.zeros((8, 20, 30), np.float32), 2, tile=64, overlap=8, multiple=16
    )
    assert seen == {((1, 3, 64, 64), (1, 8, 32, 32))}  # one call, padded to the stride


def test_onnx_session_tiled_vs_whole(tiny_model) -> None:
    sess = ModelSession(tiny_model)
    rng = np.random.default_rng(1)
    image = rng.random((3, 2 * 96, 2 * 130), dtype=np.float32)
    lidar = rng.random((8, 96, 130), dtype=np.float32)
    whole = sess.traversability(image[None], lidar[None])[0, 0]
    tiled = tiled_predict(sess.traversability, image, lidar, 2, tile=32, overlap=16, multiple=1)
    assert np.abs(tiled - whole)[4:-4, 4:-4].max() < 1e-5


def test_bad_shapes() -> None:
    run = box_model(2, 1)
    with pytest.raises(InputError, match="image_scale"):
        tiled_predict(run, np.zeros((3, 10, 10), np.float32), np.zeros((8, 10, 10), np.float32), 2)
    with pytest.raises(InputError, match="overlap"):
        tiled_predict(run, np.zeros((3, 20, 20), np.float32), np.zeros((8, 10, 10), np.float32), 2, tile=16, overlap=16)


def test_dynamic_tiles_are_balanced_and_match_the_whole_image() -> None:
    """An axis longer than the tile is cut into the fewest tiles of the shortest covering length, not full tiles.

    300 cells, tile 128, overlap 32: 4 tiles per axis either way, 108 cells long instead of 128, and
    the blended map still equals the whole-image run away from the borders.
    """
    rng = np.random.default_rng(3)
    s, h, w = 2, 300, 300
    image = rng.random((3, h * s, w * s), dtype=np.float32)
    lidar = rng.random((8, h, w), dtype=np.float32)
    box = box_model(s, radius=3)
    shapes = []

    def run(img, lid):
        shapes.append(lid.shape[2:])
        return box(img, lid)

    tiled = tiled_predict(run, image, lidar, s, tile=128, overlap=32, multiple=4)
    assert set(shapes) == {(108, 108)} and len(shapes) == len(tile_starts(300, 128, 32)) ** 2 == 16
    assert balanced_tile(300, 128, 32, 4) == 108 and balanced_tile(4096, 512, 64, 4) == 476
    whole = box(image[None], lidar[None])[0, 0]
    assert np.abs(tiled - whole)[8:-8, 8:-8].max() < 1e-3


def test_balanced_tile_covers_with_as_few_tiles() -> None:
    for n, tile, overlap, multiple in ((4096, 512, 64, 4), (1000, 256, 64, 16), (257, 256, 64, 4), (999, 100, 10, 1)):
        t = balanced_tile(n, tile, overlap, multiple)
        starts = tile_starts(n, t, overlap)
        assert t <= tile and t % multiple == 0 and len(starts) == len(tile_starts(n, tile, overlap))
        assert starts[0] == -(overlap // 2) and starts[-1] + t == n + overlap // 2
        assert all(b - a <= t - overlap for a, b in zip(starts, starts[1:]))  # neighbours overlap fully
