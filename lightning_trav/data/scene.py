"""A prepared scene on disk: file names, meta.json schema, loading and the scene index (no torch).

Layout of ``SCENES/<scene_id>/``::

    rgb.tif              uint8 x3, imagery at its own fine resolution; same footprint as the
                         LiDAR grid with ``img_factor`` imagery pixels per LiDAR cell
    height.tif           float32 mean height (m), nodata NaN
    slope.tif            float32 slope arccos(n_z) in radians, nodata NaN
    inv_intensity.tif    float32 1 - normalised intensity in [0, 1], nodata NaN
    valid.tif            uint8 1 where the cell holds enough LiDAR points
    osm_road.tif, osm_track.tif, osm_path.tif, osm_water.tif   uint8 masks
    traj_count.tif       uint16: number of kept trajectories through each cell
    trajectories.geojson LineStrings in the scene CRS; properties: id, source, length_m,
                         start [x, y], goal [x, y], n_points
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
from lightning_trav.data.channels import LIDAR_RASTERS, OSM_MASKS, RGB_FILE, VALID_FILE
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import atomic_path, read_geotiff

META_FILE = "meta.json"
INDEX_FILE = "index.json"
TRAJ_FILE = "trajectories.geojson"
TRAJ_COUNT_FILE = "traj_count"
REQUIRED_RASTERS = (*LIDAR_RASTERS, VALID_FILE, *OSM_MASKS)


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
    site: str | None = None  # region of the scene (data/sites.py); None: the scene is its own site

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
        return SceneMeta(**json.loads(path.read_text()))
    except (json.JSONDecodeError, TypeError) as exc:
        raise InputError(f"{path}: malformed scene metadata ({exc})") from None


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


def load_trajectories(path: str | Path) -> list[dict]:
    """Trajectories of a scene as dicts with an (N, 2) ``xy`` array and their properties."""
    path = Path(path)
    if not path.exists():
        return []
    gj = json.loads(path.read_text())
    out = []
    for feat in gj.get("features", []):
        props = dict(feat.get("properties") or {})
        props["xy"] = np.asarray(feat["geometry"]["coordinates"], dtype=np.float64)[:, :2]
        out.append(props)
    return out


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
        arr, g = read_geotiff(p)
        if arr.shape != grid.shape:
            raise InputError(f"{p}: shape {arr.shape} does not match the scene grid {grid.shape}")
        tol = 1e-6 * grid.res
        if abs(g.x0 - grid.x0) > tol or abs(g.y0 - grid.y0) > tol or abs(g.res - grid.res) > tol:
            raise InputError(f"{p}: georeferencing {tuple(g.transform)[:6]} differs from the scene grid {tuple(grid.transform)[:6]}")
        rasters[name] = arr
    rgb = np.zeros((3, 0, 0), np.uint8)
    if with_rgb:
        p = scene_dir / f"{RGB_FILE}.tif"
        if not p.exists():
            raise InputError(f"{p}: missing imagery raster in scene {meta.scene_id}")
        rgb, _ = read_geotiff(p)
        want = (grid.height * meta.img_factor, grid.width * meta.img_factor)
        if rgb.ndim != 3 or rgb.shape[0] != 3 or rgb.shape[1:] != want:
            raise InputError(f"{p}: imagery shape {rgb.shape} does not match (3, {want[0]}, {want[1]})")
    trajs = load_trajectories(scene_dir / TRAJ_FILE)
    return Scene(scene_dir, meta, grid, rasters, rgb, trajs)


def write_index(scenes_root: str | Path, entries: list[dict]) -> Path:
    """Write SCENES/index.json atomically."""
    path = Path(scenes_root) / INDEX_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"scenes": entries}, indent=2))
    return path


def list_scenes(scenes_root: str | Path) -> list[Path]:
    """Scene folders under a root: from index.json when present, else every folder with meta.json."""
    root = Path(scenes_root)
    idx = root / INDEX_FILE
    if idx.exists():
        entries = json.loads(idx.read_text())["scenes"]
        return [root / e["path"] for e in entries]
    if (root / META_FILE).exists():
        return [root]
    dirs = sorted(p.parent for p in root.glob(f"*/{META_FILE}"))
    if not dirs:
        raise InputError(f"{root}: no prepared scenes found (no index.json or */meta.json)")
    return dirs
