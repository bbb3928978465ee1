"""GeoTIFF read/write: tiled, compressed, with CRS and nodata; writes are atomic (temp + rename)."""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import rasterio

from lightning_trav.geo.grid import SceneGrid

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temp path beside ``path``; rename onto it only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        if tmp.exists():
            # mkstemp creates 0600 files; give the result the usual umask-derived mode
            os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except Exception as exc:
        named = full_disk_error(exc, path)  # before the partial file goes: it holds the disk's last bytes
        if named is None:
            raise
        raise named from exc
    finally:
        if tmp.exists():
            tmp.unlink()


FULL_DISK_FREE_BYTES = 1 << 20  # a write that failed with less than this free failed for want of space


def free_bytes(folder: Path) -> int | None:
    """Bytes an unprivileged process may still write in ``folder``'s file system (None if unknown)."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def full_disk_error(exc: BaseException, path: Path) -> OSError | None:
    """An ``OSError(ENOSPC)`` naming ``path`` for a write that failed on a full disk, else None (as it is).

    Python's own writes raise ENOSPC without a file name; GDAL's say only "Write failed. See
    previous exception" (libtiff prints the errno to stderr), so a raster write error with the
    disk (almost) full is taken for one.
    """
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return None if exc.filename is not None else OSError(exc.errno, exc.strerror, str(path))
    if type(exc).__module__.split(".")[0] == "rasterio":
        free = free_bytes(path.parent)
        if free is not None and free < FULL_DISK_FREE_BYTES:
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    return None


def write_geotiff(
    path: str | Path,
    data: np.ndarray,
    grid: SceneGrid,
    nodata: float | None = None,
    band_names: list[str] | None = None,
    tags: dict | None = None,
    cog: bool = False,
    overview_resampling: str | None = None,
) -> Path:
    """Write a (H, W) or (B, H, W) array on ``grid`` as a tiled, deflate-compressed GeoTIFF.

    ``cog``: a Cloud-Optimised GeoTIFF (GDAL's COG driver: 256 x 256 tiles, internal overviews,
    IFDs first, so GIS tools and HTTP range reads open a large map fast); overviews average float
    bands and take the nearest value of integer (class / code) bands unless ``overview_resampling``.
    """
    arr = data[None] if data.ndim == 2 else data
    if arr.shape[1:] != grid.shape:
        raise ValueError(f"{path}: array shape {arr.shape[1:]} does not match grid {grid.shape}")
    profile = {
        "driver": "GTiff",
        "width": grid.width,
        "height": grid.height,
        "count": arr.shape[0],
        "dtype": arr.dtype.name,
        "crs": grid.crs,
        "transform": grid.transform,
        "compress": "deflate",
        "nodata": nodata,
    }
    if cog:
        profile.update(driver="COG", blocksize=256, predictor="yes",
                       overview_resampling=overview_resampling or ("average" if arr.dtype.kind == "f" else "nearest"))
    elif grid.width >= 256 and grid.height >= 256:
        profile.update(tiled=True, blockxsize=256, blockysize=256)
    if arr.dtype.kind == "f" and not cog:
        profile["predictor"] = 3
    path = Path(path)
    with atomic_path(path) as tmp, rasterio.open(tmp, "w", **profile) as dst:
        dst.write(arr)
        if band_names:
            for i, name in enumerate(band_names, start=1):
                dst.set_band_description(i, name)
        if tags:
            dst.update_tags(**{k: str(v) for k, v in tags.items()})
    return path


def read_geotiff(path: str | Path, masked_nan: bool = False) -> tuple[np.ndarray, SceneGrid]:
    """Read all bands as (B, H, W) (squeezed to (H, W) for one band) with the grid."""
    with rasterio.open(path) as src:
        arr = src.read()
        grid = SceneGrid.from_transform(src.crs, src.transform, src.width, src.height)
        if masked_nan and src.nodata is not None and arr.dtype.kind == "f":
            arr[arr == src.nodata] = np.nan
    return (arr[0] if arr.shape[0] == 1 else arr), grid
