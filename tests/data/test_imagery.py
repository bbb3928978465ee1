"""Imagery: GeoTIFF and JPEG + world file / .aux.xml read, warped onto the LiDAR grid, bad rasters."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from affine import Affine
from pyproj import Transformer
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.data.raw.imagery import check_covers, coverage_mask, imagery_info, warp_imagery
from lightning_trav.geo.grid import SceneGrid
from tests.helpers.raw_data import write_tif

UTM10 = CRS.from_epsg(26910)


def pattern(h: int, w: int) -> np.ndarray:
    r, c = np.mgrid[0:h, 0:w]
    return np.stack([c % 256, r % 256, (r + c) % 256]).astype(np.uint8)


def test_aligned_geotiff_exact(tmp_path):
    # 0.5 m imagery aligned with a 2 m LiDAR grid (factor 4): the warp returns the same pixels
    img = pattern(200, 240)
    p = write_tif(tmp_path / "s.tif", img, UTM10, Affine(0.5, 0, 494_000.0, 0, -0.5, 4_877_100.0))
    info = imagery_info(p)
    assert info.res_m == 0.5 and info.crs.to_epsg() == 26910
    grid = SceneGrid(UTM10, 494_010.0, 4_877_090.0, 2.0, 20, 15)
    out = warp_imagery(p, grid.scaled(4))
    assert out.shape == (3, 60, 80) and out.dtype == np.uint8
    np.testing.assert_array_equal(out, img[:, 20:80, 20:100])


def _marker_image(h=600, w=600, at=(300, 200)):
    img = np.full((3, h, w), 60, np.uint8)
    r, c = at
    img[:, r - 3:r + 4, c - 3:c + 4] = 250
    return img


def test_feet_lambert_reprojected_to_utm(tmp_path):
    # a bright marker in an Oregon Lambert (ft) orthophoto lands where pyproj puts it in UTM 10N
    to_ft = Transformer.from_crs(4326, 2992, always_xy=True)
    cx, cy = to_ft.transform(-123.07, 44.05)
    t = Affine(1.0, 0, cx, 0, -1.0, cy)  # 1 ft pixels
    p = write_tif(tmp_path / "ft.tif", _marker_image(), CRS.from_epsg(2992), t)
    info = imagery_info(p)
    assert info.res_m == pytest.approx(0.3048)
    mx, my = t.c + 200.5 * t.a, t.f + 300.5 * t.e  # marker centre (col 200, row 300)
    ux, uy = Transformer.from_crs(2992, 26910, always_xy=True).transform(mx, my)
    grid = SceneGrid.from_bounds(UTM10, ux - 30, uy - 30, ux + 30, uy + 30, 0.3048 * 5).scaled(5)
    out = warp_imagery(p, grid)
    rr, cc = np.nonzero(out[0] > 200)
    mr, mc = grid.world_to_pixel(ux, uy)
    assert abs(rr.mean() + 0.5 - mr) < 1.0 and abs(cc.mean() + 0.5 - mc) < 1.0


def test_jpeg_with_world_file_and_aux_xml(tmp_path):
    # Autzen-style: JPEG, pixel-centre .wld, CRS only in the .aux.xml
    img = _marker_image(300, 400, at=(100, 250))
    x0, y0 = 494_000.0, 4_877_000.0
    jpg = tmp_path / "ortho.jpg"
    with rasterio.open(jpg, "w", driver="JPEG", width=400, height=300, count=3, dtype="uint8", quality=95) as dst:
        dst.write(img)
    for f in tmp_path.glob("ortho.jpg.aux.xml"):
        f.unlink()
    # world file: pixel size, rotation terms, then the CENTRE of the top-left pixel
    (tmp_path / "ortho.wld").write_text(f"0.5\n0\n0\n-0.5\n{x0 + 0.25}\n{y0 - 0.25}\n")
    with pytest.raises(InputError, match=r"ortho\.jpg: no CRS"):
        imagery_info(jpg)
    wkt = UTM10.to_wkt().replace("&", "&amp;").replace('"', "&quot;")
    (tmp_path / "ortho.jpg.aux.xml").write_text(f"<PAMDataset><SRS>{wkt}</SRS></PAMDataset>")
    info = imagery_info(jpg)
    assert info.crs.to_epsg() == 26910 and info.res_m == 0.5
    assert info.bounds == pytest.approx((x0, y0 - 150, x0 + 200, y0))
    grid = SceneGrid(UTM10, x0, y0, 2.0, 100, 75).scaled(4)
    out = warp_imagery(jpg, grid)
    rr, cc = np.nonzero(out[0] > 200)
    assert abs(rr.mean() - 100) < 0.6 and abs(cc.mean() - 250) < 0.6


def test_not_covering_raises(tmp_path):
    p = write_tif(tmp_path / "small.tif", pattern(100, 100), UTM10, Affine(0.5, 0, 494_000.0, 0, -0.5, 4_877_000.0))
    grid = SceneGrid(UTM10, 494_020.0, 4_877_000.0, 2.0, 30, 10).scaled(4)
    with pytest.raises(InputError, match=r"small\.tif: imagery does not cover the LiDAR extent"):
        warp_imagery(p, grid)
    with pytest.raises(InputError, match="does not cover"):
        check_covers(imagery_info(p), UTM10, (493_000.0, 4_876_000.0, 493_100.0, 4_876_100.0))
    cov = coverage_mask(imagery_info(p), SceneGrid(UTM10, 494_020.0, 4_877_000.0, 2.0, 30, 10))
    assert cov[:, :15].all() and not cov[:, 15:].any()


def test_grey_and_16bit_to_rgb(tmp_path):
    grey = (np.arange(64 * 64).reshape(64, 64) % 256).astype(np.uint8)
    p = write_tif(tmp_path / "grey.tif", grey, UTM10, Affine(1, 0, 494_000.0, 0, -1, 4_877_064.0))
    out = warp_imagery(p, SceneGrid(UTM10, 494_000.0, 4_877_064.0, 1.0, 64, 64))
    assert (out[0] == grey).all() and (out[1] == grey).all() and (out[2] == grey).all()
    deep = (np.arange(3 * 64 * 64).reshape(3, 64, 64) * 7 % 4000 + 100).astype(np.uint16)
    p = write_tif(tmp_path / "deep.tif", deep, UTM10, Affine(1, 0, 494_000.0, 0, -1, 4_877_064.0))
    out = warp_imagery(p, SceneGrid(UTM10, 494_000.0, 4_877_064.0, 1.0, 64, 64))
    assert out.dtype == np.uint8 and out.min() == 0 and out.max() == 255
    assert np.corrcoef(out[0].ravel(), deep[0].ravel())[0, 1] > 0.99


def test_geographic_imagery_resolution(tmp_path):
    # 1e-5 deg pixels at 44 N: ~0.80 m east-west, ~1.11 m north-south; resolution = the finer
    p = write_tif(tmp_path / "geo.tif", pattern(50, 50), CRS.from_epsg(4326), Affine(1e-5, 0, -123.07, 0, -1e-5, 44.05))
    assert imagery_info(p).res_m == pytest.approx(0.80, abs=0.01)


def test_bad_rasters(tmp_path):
    good = write_tif(tmp_path / "good.tif", pattern(300, 300), UTM10,
                     Affine(1, 0, 494_000.0, 0, -1, 4_877_300.0)).read_bytes()
    (tmp_path / "empty.tif").write_bytes(b"")
    (tmp_path / "garbage.tif").write_bytes(b"GIF89a not really" * 20)
    for name in ("empty.tif", "garbage.tif"):
        with pytest.raises(InputError) as ei:
            imagery_info(tmp_path / name)
        assert str(ei.value).startswith(str(tmp_path / name)) and "\n" not in str(ei.value)
    (tmp_path / "trunc.tif").write_bytes(good[: len(good) // 3])
    grid = SceneGrid(UTM10, 494_000.0, 4_877_300.0, 1.0, 300, 300)
    with pytest.raises(InputError, match=r"trunc\.tif: "):
        warp_imagery(tmp_path / "trunc.tif", grid)
    nocrs = write_tif(tmp_path / "nocrs.tif", pattern(10, 10), None, Affine(1, 0, 0, 0, -1, 10))
    with pytest.raises(InputError, match=r"nocrs\.tif: no CRS"):
        imagery_info(nocrs)
    with pytest.raises(InputError, match="file not found"):
        imagery_info(tmp_path / "nope.tif")


@pytest.mark.real
def test_autzen_jpeg_georeference(real_data):
    info = imagery_info(real_data / "autzen" / "autzen.jpg")
    assert info.res_m == pytest.approx(0.3048)
    assert "Lambert" in info.crs.to_wkt() and (info.width, info.height) == (3248, 4385)
    # the .wld gives the centre of the top-left pixel: the corner is half a foot up-left of it
    assert info.bounds[0] == pytest.approx(635615.9278659122 - 0.5)
    assert info.bounds[3] == pytest.approx(853362.1430851521 + 0.5)
