"""A prepared scene on disk: file names, meta.json schema, loading and the scene index (no torch).

Layout of ``SCENES/<scene_id>/``::

    rgb.tif              uint8 x3, imagery at its own fine resolution; same footprint as the
                         LiDAR grid with ``img_factor`` imagery pixels per LiDAR cell
    height.tif           float32 mean height (m), nodata NaN
    slope.tif            float32 slope arccos(n_z) in radians, nodata NaN
    inv_intensity.tif    float32 1 - normalised intensity in [0, 1], nodata NaN
    valid.tif            uint8 1 where the cell holds enough LiDAR points
    dtm.tif, chm.tif, canopy_cover.tif, ground_slope.tif, ground_step.tif, ground_roughness.tif,
    water_evidence.tif   float32 ground model (data/ground/model.py), NaN beyond the survey
    dtm_filled.tif       uint8 1 where dtm was interpolated (no ground return in the cell)
                         (the ground files are optional: scenes prepared before them lack them)
    osm_road.tif, osm_track.tif, osm_path.tif, osm_water.tif   uint8 masks
    traj_count.tif       uint16: number of kept trajectories through each cell
    trajectories.geojson LineStrings in WGS84 lon/lat (RFC 7946); properties: id, source,
                         length_m, start [x, y], goal [x, y] (scene CRS), n_points
    trajectories_utm.geojson  the same in the scene CRS (what ``load_trajectories`` reads;
                         an older scene has only trajectories.geojson, in the scene CRS)
    meta.json            see ``SceneMeta``

``SCENES/index.json`` lists every scene: {"scenes": [{"id", "path", "bounds", "crs", "labeled", "site"}]}.
A scene folder is complete only when meta.json exists (it is written last, atomically).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.channels import GROUND_MASK, GROUND_RASTERS, LIDAR_RASTERS, OSM_MASKS, RGB_FILE, VALID_FILE
from lightning_trav.geo.geojson import projected_sibling
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import atomic_path, read_geotiff
from lightning_trav.output_dirs import safe_component

META_FILE = "meta.json"
INDEX_FILE = "index.json"
TRAJ_FILE = "trajectories.geojson"
TRAJ_COUNT_FILE = "traj_count"
REQUIRED_RASTERS = (*LIDAR_RASTERS, VALID_FILE, *OSM_MASKS)
OPTIONAL_RASTERS = (*GROUND_RASTERS, GROUND_MASK)  # the ground model: absent in scenes prepared before it
SCENE_FILES = tuple(f"{n}.tif" for n in (*REQUIRED_RASTERS, TRAJ_COUNT_FILE, RGB_FILE))  # + meta.json
RESERVED_IDS = {INDEX_FILE}  # names in a scenes root that are not scenes


def check_scene_id(scene_id: object, source: str | Path) -> str:
    """``scene_id`` if it can name a scene folder: one plain path component, not a reserved name."""
    try:
        sid = safe_component(scene_id, "scene id")
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    if sid.lower() in RESERVED_IDS:
        raise InputError(f"{source}: scene id {sid!r} is reserved (the scenes root's own file); rename it")
    return sid


@dataclass
class SceneMeta:
    """Contents of meta.json."""

    scene_id: str
    grid: dict  # SceneGrid.to_dict() of the LiDAR grid
    img_res: float  # imagery ground resolution (m)
    img_factor: int  # imagery pixels per LiDAR cell (integer)
    g_res: float  # LiDAR cell size (m) == grid["res"]
    point_density: float  # LiDAR points per m^2 over the footprint
    n_points: int
    height_offset: float  # median valid height, subtracted in the model's height channel
    labeled: bool  # has at least one kept trajectory
    n_trajectories: int = 0
    km_driven: float = 0.0
    share_outside_osm: float | None = None  # share of driven distance > 5 m from OSM ways
    traces_kept: list = field(default_factory=list)  # [{"file", "name", "length_m"}]
    traces_dropped: list = field(default_factory=list)  # [{"file", "name", "reason"}]
    sources: dict = field(default_factory=dict)  # modality -> source file
    extra: dict = field(default_factory=dict)
    site: str | None = None  # region of the scene (data/prepare/sites.py); None: the scene is its own site
    # how the ground model was made: {"source": "classes" | "filter", "classes" | "filter" + "params",
    # "interpolation", "filled_share", "ground_share", ...}; {} in a scene prepared before it
    ground: dict = field(default_factory=dict)

    @property
    def scene_grid(self) -> SceneGrid:
        """The LiDAR grid."""
        return SceneGrid.from_dict(self.grid)


def write_meta(scene_dir: str | Path, meta: SceneMeta) -> Path:
    """Write meta.json atomically (the scene's completion marker)."""
    path = Path(scene_dir) / META_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(asdict(meta), indent=2))
    return path


def read_meta(scene_dir: str | Path) -> SceneMeta:
    """Read meta.json, with a one-line error if absent or malformed."""
    path = Path(scene_dir) / META_FILE
    if not path.exists():
        raise InputError(f"{path}: missing; {scene_dir} is not a prepared scene (run `prepare`)")
    try:
        meta = SceneMeta(**json.loads(path.read_text()))
    except (json.JSONDecodeError, TypeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: malformed scene metadata ({exc})") from None
    # scene_id is joined into output paths (benchmark routes, predict maps): it must stay inside them
    check_scene_id(meta.scene_id, path)
    return meta


def scene_complete(scene_dir: str | Path) -> bool:
    """True when meta.json is readable and every file of a prepared scene exists."""
    scene_dir = Path(scene_dir)
    try:
        meta = read_meta(scene_dir)
    except InputError:
        return False
    files = [*SCENE_FILES, *([TRAJ_FILE] if meta.sources.get("traces") else [])]
    if meta.ground:  # prepared with the ground model: its files are part of the scene
        files += [f"{n}.tif" for n in OPTIONAL_RASTERS]
    return all((scene_dir / f).is_file() for f in files)


@dataclass
class Scene:
    """A loaded scene: rasters on the LiDAR grid, imagery on its finer grid, trajectories."""

    path: Path
    meta: SceneMeta
    grid: SceneGrid
    rasters: dict[str, np.ndarray]  # name -> (H, W) on ``grid``
    rgb: np.ndarray  # uint8 (3, H*f, W*f)
    trajectories: list[dict]  # {"id", "xy": (N, 2) array in scene CRS, "start", "goal", ...}

    @property
    def scene_id(self) -> str:
        """Scene identifier."""
        return self.meta.scene_id

    @property
    def missing_rasters(self) -> tuple[str, ...]:
        """The optional rasters (the ground model) this scene has no file for, in OPTIONAL_RASTERS order."""
        return tuple(n for n in OPTIONAL_RASTERS if n not in self.rasters)

    @property
    def has_ground(self) -> bool:
        """True when every ground raster (and the dtm_filled mask) was loaded."""
        return not self.missing_rasters


def load_trajectories(path: str | Path) -> list[dict]:
    """Trajectories of a scene as dicts with an (N, 2) ``xy`` array (scene CRS) and their properties.

    Reads the scene-CRS sibling ``<stem>_utm.geojson`` when present (``path`` is then lon/lat).
    """
    path = Path(path)
    projected = projected_sibling(path)
    path = projected if projected.exists() else path
    if not path.exists():
        return []
    try:
        gj = json.loads(path.read_text())
        out = []
        for feat in gj.get("features", []):
            props = dict(feat.get("properties") or {})
            props["xy"] = np.asarray(feat["geometry"]["coordinates"], dtype=np.float64)[:, :2]
            out.append(props)
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError, KeyError, TypeError, ValueError,
            IndexError) as exc:
        raise InputError(f"{path}: malformed trajectories GeoJSON ({type(exc).__name__}: {exc}); "
                         f"rerun `prepare` for this scene") from None
    return out


def raster_error(path: Path, exc: Exception) -> InputError | None:
    """One-line error for a GeoTIFF rasterio cannot open or read (truncated, corrupt); None for other errors."""
    if type(exc).__module__.split(".")[0] != "rasterio":  # rasterio/GDAL raise RasterioIOError or CPLE_*
        return None
    return InputError(f"{path}: unreadable GeoTIFF, truncated or corrupt ({str(exc).splitlines()[0]}); "
                      f"rerun `prepare` for this scene")


def _read_raster(path: Path) -> tuple[np.ndarray, SceneGrid]:
    """read_geotiff with a one-line error for a truncated or corrupt file."""
    try:
        return read_geotiff(path)
    except Exception as exc:
        err = raster_error(path, exc)
        if err is None:
            raise
        raise err from None


def check_on_grid(path: Path, shape: tuple[int, ...], g: SceneGrid, grid: SceneGrid) -> None:
    """Raise when a LiDAR-grid raster's (H, W) ``shape`` or georeferencing ``g`` differs from the scene grid."""
    if tuple(shape) != grid.shape:
        raise InputError(f"{path}: shape {tuple(shape)} does not match the scene grid {grid.shape}")
    tol = 1e-6 * grid.res
    if abs(g.x0 - grid.x0) > tol or abs(g.y0 - grid.y0) > tol or abs(g.res - grid.res) > tol:
        raise InputError(f"{path}: georeferencing {tuple(g.transform)[:6]} differs from the scene grid "
                         f"{tuple(grid.transform)[:6]}")


def check_imagery_shape(path: Path, shape: tuple[int, ...], grid: SceneGrid, img_factor: int) -> None:
    """Raise unless the imagery is (3, H * img_factor, W * img_factor) over the LiDAR grid (H, W)."""
    want = (grid.height * img_factor, grid.width * img_factor)
    if len(shape) != 3 or shape[0] != 3 or tuple(shape[1:]) != want:
        raise InputError(f"{path}: imagery shape {tuple(shape)} does not match (3, {want[0]}, {want[1]})")


def load_scene(scene_dir: str | Path, with_rgb: bool = True) -> Scene:
    """Load a prepared scene, checking that every raster exists and shares the grid."""
    scene_dir = Path(scene_dir)
    meta = read_meta(scene_dir)
    grid = meta.scene_grid
    rasters: dict[str, np.ndarray] = {}
    for name in (*REQUIRED_RASTERS, TRAJ_COUNT_FILE):
        p = scene_dir / f"{name}.tif"
        if not p.exists():
            if name == TRAJ_COUNT_FILE:
                rasters[name] = np.zeros(grid.shape, np.uint16)
                continue
            raise InputError(f"{p}: missing raster '{name}' in scene {meta.scene_id}")
        arr, g = _read_raster(p)
        check_on_grid(p, arr.shape, g, grid)
        rasters[name] = arr
    for name in OPTIONAL_RASTERS:
        p = scene_dir / f"{name}.tif"
        if p.exists():
            arr, g = _read_raster(p)
            check_on_grid(p, arr.shape, g, grid)
            rasters[name] = arr
    rgb = np.zeros((3, 0, 0), np.uint8)
    if with_rgb:
        p = scene_dir / f"{RGB_FILE}.tif"
        if not p.exists():
            raise InputError(f"{p}: missing imagery raster in scene {meta.scene_id}")
        rgb, _ = _read_raster(p)
        check_imagery_shape(p, rgb.shape, grid, meta.img_factor)
    trajs = load_trajectories(scene_dir / TRAJ_FILE)
    return Scene(scene_dir, meta, grid, rasters, rgb, trajs)


def write_index(scenes_root: str | Path, entries: list[dict]) -> Path:
    """Write SCENES/index.json atomically."""
    path = Path(scenes_root) / INDEX_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"scenes": entries}, indent=2))
    return path


def read_index(scenes_root: str | Path) -> list[dict]:
    """Entries of SCENES/index.json, each ``path`` resolved to a folder directly under the root.

    A downloaded scenes folder must not make readers open files elsewhere: a path that is
    absolute, holds '..' or a separator is an error.
    """
    root = Path(scenes_root)
    idx = root / INDEX_FILE
    try:
        entries = json.loads(idx.read_text())["scenes"]
        if not isinstance(entries, list):
            raise TypeError("'scenes' is not a list")
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"{idx}: malformed scene index ({type(exc).__name__}: {exc})") from None
    out = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or "path" not in e:
            raise InputError(f"{idx}: entry {i} has no 'path' (rerun `prepare` to rewrite the index)")
        out.append({**e, "path": root / check_scene_id(e["path"], f"{idx}: entry {i} path")})
    return out


def list_scenes(scenes_root: str | Path) -> list[Path]:
    """Scene folders under a root: from index.json when present, else every folder with meta.json."""
    root = Path(scenes_root)
    idx = root / INDEX_FILE
    if idx.exists():
        return [e["path"] for e in read_index(root)]
    if (root / META_FILE).exists():
        return [root]
    dirs = sorted(p.parent for p in root.glob(f"*/{META_FILE}"))
    if not dirs:
        raise InputError(f"{root}: no prepared scenes found (no index.json or */meta.json)")
    return dirs
