"""The ground rasters as optional LiDAR channels: the stack, the typed option, and scenes that lack them."""

from __future__ import annotations

import numpy as np
import pytest

from lightning_trav import InputError
from lightning_trav.data.channels import GROUND_RASTERS, LIDAR_CHANNELS, build_lidar_stack, check_lidar_channels
from lightning_trav.models.options import NetworkOptions
from tests.helpers.scenes import ground_model_rasters

GROUND_NET = [*LIDAR_CHANNELS, *GROUND_RASTERS]


def _rasters(n: int = 6) -> dict[str, np.ndarray]:
    valid = np.ones((n, n), np.uint8)
    valid[0, 0] = 0
    dtm = np.full((n, n), 104.0)
    dtm[0, 0] = np.nan
    chm = np.zeros((n, n))
    chm[3:, :] = 12.0
    r = {name: np.zeros((n, n), np.float32) for name in LIDAR_CHANNELS}
    r.update(height=dtm + 0.5 * chm, valid=valid, **ground_model_rasters(dtm, chm, 1.0))
    return r


def test_ground_channels_follow_the_default_stack_with_heights_relative_to_the_offset():
    r = _rasters()
    old = build_lidar_stack(r, 100.0)
    new = build_lidar_stack(r, 100.0, GROUND_NET)
    assert old.shape[0] == len(LIDAR_CHANNELS) and new.shape[0] == len(GROUND_NET)
    np.testing.assert_array_equal(new[: len(LIDAR_CHANNELS)], old)  # the priors read these by position
    dtm = new[GROUND_NET.index("dtm")]
    assert dtm[1, 1] == pytest.approx(4.0) and dtm[0, 0] == 0.0  # relative to height_offset; no NaN
    assert new[GROUND_NET.index("chm")][4, 4] == 12.0 and new[GROUND_NET.index("canopy_cover")][4, 4] == 1.0
    assert np.isfinite(new).all()


def test_a_scene_without_a_ground_raster_is_refused_naming_scene_and_raster():
    r = {k: v for k, v in _rasters().items() if k != "chm"}
    with pytest.raises(InputError, match=r"^scenes/old_s01: no chm.tif, which the model's LiDAR channel 'chm' needs"):
        build_lidar_stack(r, 100.0, GROUND_NET, "scenes/old_s01")
    build_lidar_stack(r, 100.0)  # the default channels need no ground raster


def test_the_network_option_lists_the_channels_and_refuses_bad_lists():
    assert NetworkOptions().lidar_channels == list(LIDAR_CHANNELS)  # existing checkpoints load as before
    assert NetworkOptions.from_dict({"lidar_channels": GROUND_NET}).as_kwargs()["lidar_channels"] == GROUND_NET
    with pytest.raises(InputError, match="must begin with the default channels"):
        NetworkOptions(lidar_channels=["dtm", *LIDAR_CHANNELS])
    with pytest.raises(InputError, match="distinct ground rasters"):
        check_lidar_channels([*LIDAR_CHANNELS, "dtm", "dtm"])
    with pytest.raises(InputError, match="distinct ground rasters"):
        NetworkOptions(lidar_channels=[*LIDAR_CHANNELS, "ndvi"])
    with pytest.raises(InputError, match="lidar_channels"):
        NetworkOptions(lidar_channels="dtm")


def test_ground_network_takes_the_extra_channels():
    torch = pytest.importorskip("torch")
    from lightning_trav.models.network import build_network

    net = build_network(image_scale=2, lidar_channels=GROUND_NET).eval()
    assert net.lidar_channels == tuple(GROUND_NET)
    with torch.no_grad():
        out = net(torch.rand(1, 3, 64, 64), torch.rand(1, len(GROUND_NET), 32, 32))
        assert out["traversability"].shape == (1, 1, 32, 32)
        with pytest.raises(ValueError, match="dtm"):
            net(torch.rand(1, 3, 64, 64), torch.rand(1, len(LIDAR_CHANNELS), 32, 32))
