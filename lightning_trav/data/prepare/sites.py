"""Sites: the region a scene belongs to (scenes of one site share terrain and driving habits; no torch).

A scene's site comes from a sites file when one is given (``prepare --sites FILE``: CSV rows
``stem,site`` with an optional ``scene,site`` header, or a JSON object ``{stem: site}``), else
from single-linkage clustering of the scene centres: two scenes whose centres lie within
``radius_km`` (default 20 km) of each other are one site, and so is every chain of such
scenes. A clustered site is named after the mean centre of its scenes, ``site_<lat>_<lon>``
with two decimals (about 1 km), so two scene folders prepared over the same region usually
get the same names; a sites file makes that certain.

Splits keep each site's scenes in train, val and test (``splits.make_splits``) and the
benchmark tunes a site's geometric baseline on that site's training trajectories.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from lightning_trav import InputError

DEFAULT_SITE_RADIUS_KM = 20.0
EARTH_RADIUS_KM = 6371.0088


def read_sites_file(path: str | Path) -> dict[str, str]:
    """Stem -> site from a CSV (``stem,site`` rows, optional header) or JSON (``{stem: site}``) file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: sites file not found")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # whatever the locale; a BOM from spreadsheets is fine
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); "
                         f"save the sites file as UTF-8") from None
    if path.suffix.lower() == ".json":
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(raw, dict) or not all(isinstance(v, str) and v for v in raw.values()):
            raise InputError(f"{path}: expected a JSON object mapping scene stem -> site name (string)")
        return {str(k): v for k, v in raw.items()}
    out: dict[str, str] = {}
    for i, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        row = [c.strip() for c in row]
        if not row or not any(row) or row[0].startswith("#"):
            continue
        if len(row) != 2 or not row[0] or not row[1]:
            raise InputError(f"{path}: line {i}: expected 'stem,site', got {','.join(row)!r}")
        if i == 1 and row[0].lower() in ("scene", "stem", "scene_id", "id") and row[1].lower() == "site":
            continue  # header
        if row[0] in out and out[row[0]] != row[1]:
            raise InputError(f"{path}: line {i}: scene '{row[0]}' given two sites ({out[row[0]]}, {row[1]})")
        out[row[0]] = row[1]
    if not out:
        raise InputError(f"{path}: no 'stem,site' rows")
    return out


def haversine_km(lon1: np.ndarray, lat1: np.ndarray, lon2: np.ndarray, lat2: np.ndarray) -> np.ndarray:
    """Great-circle distance in km between lon/lat points (degrees), broadcast."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    a = np.sin((p2 - p1) / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(np.radians(lon2 - lon1) / 2) ** 2
    return 2 * EARTH_RADIUS_KM * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def cluster_sites(centres: dict[str, tuple[float, float]], radius_km: float = DEFAULT_SITE_RADIUS_KM) -> dict[str, str]:
    """Scene id -> site name by single-linkage clustering of (lon, lat) centres at ``radius_km``."""
    if not radius_km > 0:
        raise InputError(f"--site-radius-km {radius_km}: must be positive")
    ids = sorted(centres)
    lon = np.array([centres[i][0] for i in ids], np.float64)
    lat = np.array([centres[i][1] for i in ids], np.float64)
    near = haversine_km(lon[:, None], lat[:, None], lon[None, :], lat[None, :]) <= radius_km
    label = -np.ones(len(ids), int)
    for i in range(len(ids)):  # connected components of the "within radius" graph
        if label[i] >= 0:
            continue
        label[i], stack = i, [i]
        while stack:
            j = stack.pop()
            for k in np.flatnonzero(near[j] & (label < 0)):
                label[k] = i
                stack.append(int(k))
    out = {}
    for lab in np.unique(label):
        members = label == lab
        # Mean of unit vectors: a site straddling the antimeridian keeps a sensible centre.
        rad = np.radians(lon[members])
        mlon = math.degrees(math.atan2(np.sin(rad).mean(), np.cos(rad).mean()))
        name = f"site_{lat[members].mean():.2f}_{mlon:.2f}"
        for i in np.flatnonzero(members):
            out[ids[i]] = name
    return out


def scene_centre_lonlat(grid_dict: dict) -> tuple[float, float]:
    """(lon, lat) of the centre of a scene grid given as ``SceneGrid.to_dict()``."""
    from lightning_trav.geo.crs import to_wgs84
    from lightning_trav.geo.grid import SceneGrid

    g = SceneGrid.from_dict(grid_dict)
    left, bottom, right, top = g.bounds
    lon, lat = to_wgs84(g.crs, np.array([(left + right) / 2]), np.array([(bottom + top) / 2]))
    return float(np.asarray(lon)[0]), float(np.asarray(lat)[0])


def assign_sites(
    grids: dict[str, dict], sites_file: dict[str, str] | None = None, radius_km: float = DEFAULT_SITE_RADIUS_KM,
    source: str = "--sites",
) -> dict[str, str]:
    """Scene id -> site: from the sites file's mapping when given, else by clustering scene centres.

    With ``sites_file`` every scene must be in it; otherwise the centres of ``grids`` (scene id
    -> ``SceneGrid.to_dict()``) are clustered.
    """
    if sites_file is not None:
        missing = sorted(set(grids) - set(sites_file))
        if missing:
            more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            raise InputError(f"{source}: no site for scene(s) {', '.join(missing[:5])}{more}")
        return {s: sites_file[s] for s in grids}
    return cluster_sites({s: scene_centre_lonlat(g) for s, g in grids.items()}, radius_km)
