"""The scene grid: a north-up raster grid in a projected CRS, with world <-> pixel maps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from affine import Affine
from rasterio.crs import CRS


@dataclass(frozen=True)
class SceneGrid:
    """North-up grid: ``width`` x ``height`` cells of ``res`` metres, top-left corner at (x0, y0)."""

    crs: CRS
    x0: float
    y0: float
    res: float
    width: int
    height: int

    @property
    def transform(self) -> Affine:
        """Affine transform of the cell corners (rasterio convention)."""
        return Affine(self.res, 0.0, self.x0, 0.0, -self.res, self.y0)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (self.height, self.width)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) in CRS units."""
        return (self.x0, self.y0 - self.height * self.res, self.x0 + self.width * self.res, self.y0)

    def world_to_pixel(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (row, col) of world points; cell centres sit at integer + 0.5."""
        col = (np.asarray(x, dtype=np.float64) - self.x0) / self.res
        row = (self.y0 - np.asarray(y, dtype=np.float64)) / self.res
        return row, col

    def world_to_cell(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Integer (row, col) of the cells holding world points (may be outside the grid)."""
        row, col = self.world_to_pixel(x, y)
        return np.floor(row).astype(np.int64), np.floor(col).astype(np.int64)

    def cell_to_world(self, row: np.ndarray | float, col: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of cell centres."""
        x = self.x0 + (np.asarray(col, dtype=np.float64) + 0.5) * self.res
        y = self.y0 - (np.asarray(row, dtype=np.float64) + 0.5) * self.res
        return x, y

    def contains_cell(self, row: np.ndarray | int, col: np.ndarray | int) -> np.ndarray:
        """True where (row, col) is inside the grid."""
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)

    def scaled(self, factor: int) -> SceneGrid:
        """The same footprint at ``factor`` times finer cells (e.g. imagery pixels per LiDAR cell)."""
        return SceneGrid(self.crs, self.x0, self.y0, self.res / factor, self.width * factor, self.height * factor)

    def window(self, row0: int, col0: int, height: int, width: int) -> SceneGrid:
        """Sub-grid starting at cell (row0, col0)."""
        return SceneGrid(
            self.crs, self.x0 + col0 * self.res, self.y0 - row0 * self.res, self.res, width, height
        )

    @classmethod
    def from_bounds(cls, crs: CRS, left: float, bottom: float, right: float, top: float, res: float) -> SceneGrid:
        """Smallest grid of ``res`` cells snapped to multiples of ``res`` covering the bounds."""
        x0 = np.floor(left / res) * res
        y0 = np.ceil(top / res) * res
        width = int(np.ceil((right - x0) / res - 1e-9))
        height = int(np.ceil((y0 - bottom) / res - 1e-9))
        return cls(CRS.from_user_input(crs), float(x0), float(y0), float(res), max(width, 1), max(height, 1))

    @classmethod
    def from_transform(cls, crs: CRS, transform: Affine, width: int, height: int) -> SceneGrid:
        """Grid from a north-up rasterio transform with square cells."""
        rotated = abs(transform.b) > 1e-12 or abs(transform.d) > 1e-12
        if rotated or abs(transform.a + transform.e) > 1e-9 * abs(transform.a):
            raise ValueError(f"transform is not north-up with square cells: {tuple(transform)[:6]}")
        return cls(CRS.from_user_input(crs), transform.c, transform.f, transform.a, int(width), int(height))

    def to_dict(self) -> dict:
        """JSON-serialisable form (CRS as WKT)."""
        return {
            "crs": self.crs.to_wkt(),
            "epsg": self.crs.to_epsg(),
            "x0": self.x0,
            "y0": self.y0,
            "res": self.res,
            "width": self.width,
            "height": self.height,
        }

    @classmethod
    def from_dict(cls, d: dict) -> SceneGrid:
        """Inverse of :meth:`to_dict`."""
        crs = CRS.from_epsg(d["epsg"]) if d.get("epsg") else CRS.from_wkt(d["crs"])
        return cls(crs, float(d["x0"]), float(d["y0"]), float(d["res"]), int(d["width"]), int(d["height"]))
