"""Prepared scenes read by window: small metadata in memory, pixels read when a crop needs them (no torch).

A training crop needs one window of each raster, not the whole scene, so a :class:`WindowedScene`
holds only meta.json's few numbers and the trajectories' cell chains, and reads pixels per window
(rasterio windowed reads: GDAL decodes only the 256 x 256 tiles, or the strips of a small raster,
that the window touches; see ``geo/raster_io.write_geotiff``). Memory then does not grow with the
number of scenes. ``preload()`` instead keeps the scene's model-ready arrays in memory (fast for a
few small scenes), sliced by the same windows, so both paths give identical samples.

Open datasets live in a small per-process LRU (:class:`OpenRasters`): a DataLoader worker opens its
own on first use (handles inherited from the parent across a fork are dropped, never shared), and a
scene pickles without them. GDAL's block cache is bounded once per process (``GDAL_CACHE_MB``), since
its default, 5 % of physical memory, would fill with the tiles of every scene visited.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rasterio
from rasterio.env import get_gdal_config, set_gdal_config
from rasterio.windows import Window

from lightning_trav import InputError
from lightning_trav.data.channels import (
    LIDAR_CHANNELS,
    RGB_FILE,
    build_lidar_stack,
    missing_channels,
    stack_rasters,
)
from lightning_trav.data.raw.rasterize import polyline_cells
from lightning_trav.data.scene import (
    META_FILE,
    REQUIRED_RASTERS,
    TRAJ_COUNT_FILE,
    TRAJ_FILE,
    check_imagery_shape,
    check_on_grid,
    load_trajectories,
    raster_error,
    read_meta,
)
from lightning_trav.geo.grid import SceneGrid

GDAL_CACHE_MB = 128  # GDAL block cache per process (unless GDAL_CACHEMAX is set by the user)
MAX_OPEN = 256  # open datasets per process: about twenty scenes of 13 rasters (well under `ulimit -n`)


class OpenRasters:
    """Per-process LRU of open rasterio datasets, bounded in count."""

    def __init__(self, max_open: int = MAX_OPEN) -> None:
        """At most ``max_open`` datasets stay open; the least recently read is closed first."""
        self.max_open = max(1, int(max_open))
        self._pid: int | None = None
        self._open: OrderedDict[Path, rasterio.io.DatasetReader] = OrderedDict()

    def get(self, path: Path) -> rasterio.io.DatasetReader:
        """The open dataset of ``path``, opened in this process on first use."""
        if self._pid != os.getpid():
            # A forked DataLoader worker: the parent's handles share its file offsets and GDAL
            # state, so this process starts afresh (dropping, not closing, what it inherited).
            self._open = OrderedDict()
            self._pid = os.getpid()
            _bound_gdal_cache()
        src = self._open.get(path)
        if src is not None:
            self._open.move_to_end(path)
            return src
        try:
            src = rasterio.open(path)
        except Exception as exc:
            err = raster_error(path, exc)
            if err is None:
                raise
            raise err from None
        self._open[path] = src
        while len(self._open) > self.max_open:
            self._open.popitem(last=False)[1].close()
        return src

    def close(self) -> None:
        """Close every dataset this process opened."""
        if self._pid == os.getpid():
            for src in self._open.values():
                src.close()
        self._open = OrderedDict()

    def __len__(self) -> int:
        return len(self._open) if self._pid == os.getpid() else 0


OPEN_RASTERS = OpenRasters()


def _bound_gdal_cache() -> None:
    """Cap GDAL's block cache for this process unless the user chose a size (env var or config)."""
    if "GDAL_CACHEMAX" not in os.environ and get_gdal_config("GDAL_CACHEMAX") is None:
        set_gdal_config("GDAL_CACHEMAX", GDAL_CACHE_MB)


def take_window(arr: np.ndarray, r0: int, c0: int, h: int, w: int) -> np.ndarray:
    """(C, h, w) window of a (C, H, W) array; cells outside the array are zero (valid = 0)."""
    _, H, W = arr.shape
    if r0 >= 0 and c0 >= 0 and r0 + h <= H and c0 + w <= W:
        return arr[:, r0 : r0 + h, c0 : c0 + w]
    out = np.zeros((arr.shape[0], h, w), arr.dtype)
    ra, rb, ca, cb = max(r0, 0), min(r0 + h, H), max(c0, 0), min(c0 + w, W)
    if ra < rb and ca < cb:
        out[:, ra - r0 : rb - r0, ca - c0 : cb - c0] = arr[:, ra:rb, ca:cb]
    return out


def read_window(path: Path, r0: int, c0: int, h: int, w: int) -> np.ndarray:
    """(B, h, w) window of every band of the GeoTIFF ``path``, zero outside it (as ``take_window``)."""
    src = OPEN_RASTERS.get(path)
    H, W = src.height, src.width
    ra, rb, ca, cb = max(r0, 0), min(r0 + h, H), max(c0, 0), min(c0 + w, W)
    try:
        if (ra, rb, ca, cb) == (r0, r0 + h, c0, c0 + w):
            return src.read(window=Window(c0, r0, w, h))
        out = np.zeros((src.count, h, w), src.dtypes[0])
        if ra < rb and ca < cb:
            out[:, ra - r0 : rb - r0, ca - c0 : cb - c0] = src.read(window=Window(ca, ra, cb - ca, rb - ra))
        return out
    except Exception as exc:
        err = raster_error(path, exc)
        if err is None:
            raise
        raise err from None


def scene_fingerprint(scene_dir: str | Path) -> str:
    """Short digest of meta.json and the imagery file's size and mtime.

    A feature cache written for one preparation of a scene id is then never served for another
    (e.g. a regenerated world).
    """
    d = Path(scene_dir)
    h = hashlib.sha1((d / META_FILE).read_bytes())
    img = d / f"{RGB_FILE}.tif"
    if img.exists():
        st = img.stat()
        h.update(f"{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:12]


def check_not_truncated(src: rasterio.io.DatasetReader, path: Path) -> None:
    """Raise when the GeoTIFF's last block (of any band) ends past the end of the file.

    GDAL writes blocks in order, so a file cut short (an interrupted copy) loses its last block
    first. Whole-scene reads found that at setup; windowed reads would find it only when a crop
    touches the lost part, mid-training, so the header is checked instead (no pixel is read).
    """
    bh, bw = src.block_shapes[0]
    last = f"{-(-src.width // bw) - 1}_{-(-src.height // bh) - 1}"
    ends = []
    for b in range(1, src.count + 1):
        off, size = (src.get_tag_item(f"BLOCK_{k}_{last}", "TIFF", bidx=b) for k in ("OFFSET", "SIZE"))
        if off is not None and size is not None:
            ends.append(int(off) + int(size))
    size = path.stat().st_size
    if ends and max(ends) > size:
        raise InputError(f"{path}: unreadable GeoTIFF, truncated or corrupt (its last block ends at byte "
                         f"{max(ends)}, the file has {size}); rerun `prepare` for this scene")


@dataclass
class WindowedScene:
    """One prepared scene: its grid, trajectory cell chains and the means to read any window."""

    scene_id: str
    path: Path
    grid: SceneGrid
    img_factor: int
    height_offset: float
    chains: list[np.ndarray]  # per trajectory: int32 (N, 2) dense cell chain (row, col)
    labeled: bool
    fingerprint: str = ""  # changes when the scene is re-prepared (feature-cache key)
    has_traj_count: bool = True  # an older scene without traj_count.tif reads zeros
    lidar_channels: tuple[str, ...] = LIDAR_CHANNELS  # the model's LiDAR input channels
    _arrays: dict[str, np.ndarray] | None = field(default=None, repr=False)

    def read(self, r0: int, c0: int, h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Model-ready window at LiDAR cell (r0, c0), h x w cells; zero (invalid) outside the scene.

        Returns the float32 (C, h, w) LiDAR stack (``lidar_channels``), the float32 (1, h, w) any-trajectory mask and
        the uint8 (3, h * f, w * f) imagery (``f = img_factor``).
        """
        f = self.img_factor
        if self._arrays is not None:
            a = self._arrays
            return (take_window(a["lidar"], r0, c0, h, w), take_window(a["traj_any"], r0, c0, h, w),
                    take_window(a["rgb"], r0 * f, c0 * f, h * f, w * f))
        d = self.path
        rasters = {n: read_window(d / f"{n}.tif", r0, c0, h, w)[0] for n in stack_rasters(self.lidar_channels)}
        # Padding is zero in every raster, hence valid = 0 there: the stack's padding is zero too.
        lidar = build_lidar_stack(rasters, self.height_offset, self.lidar_channels, str(d))
        if self.has_traj_count:
            traj_any = (read_window(d / f"{TRAJ_COUNT_FILE}.tif", r0, c0, h, w) > 0).astype(np.float32)
        else:
            traj_any = np.zeros((1, h, w), np.float32)
        rgb = read_window(d / f"{RGB_FILE}.tif", r0 * f, c0 * f, h * f, w * f)
        return lidar, traj_any, rgb

    def read_all(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whole scene, as :meth:`read` gives a window (for whole-scene predict)."""
        return self.read(0, 0, *self.grid.shape)

    def preload(self) -> WindowedScene:
        """Keep the whole scene's arrays in memory from now on (memory grows with the scene count)."""
        if self._arrays is None:
            lidar, traj_any, rgb = self.read_all()
            self._arrays = {"lidar": lidar, "traj_any": traj_any, "rgb": rgb}
        return self

    @property
    def preloaded(self) -> bool:
        """True once :meth:`preload` holds the scene in memory."""
        return self._arrays is not None


def open_scene(scene_dir: str | Path, lidar_channels: tuple[str, ...] = LIDAR_CHANNELS) -> WindowedScene:
    """A prepared scene's metadata and trajectory chains; every raster's header is checked, no pixel read.

    Checks what ``load_scene`` checks (every raster present, on the scene grid; imagery of the
    right shape; no file cut short) from the file headers, so a broken scene fails here, not
    mid-training; ``lidar_channels`` (the model's) may add ground rasters the scene must hold.
    """
    scene_dir = Path(scene_dir)
    meta = read_meta(scene_dir)
    grid = meta.scene_grid
    f = int(meta.img_factor)
    has_count = (scene_dir / f"{TRAJ_COUNT_FILE}.tif").exists()
    extra = [n for n in stack_rasters(lidar_channels) if n not in REQUIRED_RASTERS]
    missing_channels([n for n in extra if (scene_dir / f"{n}.tif").exists()] + list(REQUIRED_RASTERS),
                     lidar_channels, str(scene_dir))
    for name in (*REQUIRED_RASTERS, *extra, *([TRAJ_COUNT_FILE] if has_count else []), RGB_FILE):
        p = scene_dir / f"{name}.tif"
        if not p.exists():
            what = "imagery raster" if name == RGB_FILE else f"raster '{name}'"
            raise InputError(f"{p}: missing {what} in scene {meta.scene_id}")
        try:
            with rasterio.open(p) as src:
                shape = (src.count, src.height, src.width)
                g = SceneGrid.from_transform(src.crs, src.transform, src.width, src.height)
                check_not_truncated(src, p)
        except Exception as exc:
            err = raster_error(p, exc)
            if err is None:
                raise
            raise err from None
        if name == RGB_FILE:
            check_imagery_shape(p, shape, grid, f)
        else:
            check_on_grid(p, shape[1:], g, grid)
    chains = []
    for traj in load_trajectories(scene_dir / TRAJ_FILE):
        rows, cols = polyline_cells(grid, traj["xy"])
        if len(rows) >= 2:
            chains.append(np.stack([rows, cols], axis=1).astype(np.int32))
    return WindowedScene(
        meta.scene_id, scene_dir, grid, f, float(meta.height_offset), chains, bool(meta.labeled and chains),
        scene_fingerprint(scene_dir), has_count, tuple(lidar_channels),
    )
