"""Finding the scenes of a raw folder: ``pointcloud/ geotiff/ OSM/ trajectories/``, files matched by stem."""

from __future__ import annotations

from pathlib import Path

from lightning_trav import InputError
from lightning_trav.data.raw.imagery import IMAGERY_SUFFIXES
from lightning_trav.data.raw.lidar import LIDAR_SUFFIXES

FOLDERS = {"lidar": "pointcloud", "imagery": "geotiff", "osm": "OSM", "traces": "trajectories"}
OSM_SUFFIXES = (".gpkg", ".osm.gz", ".osm.bz2", ".osm.pbf", ".pbf", ".osm", ".geojson", ".json")
TRACE_SUFFIXES = (".kml", ".kmz", ".gpx")
Sources = dict[str, list[Path]]  # modality -> files of one scene
SUFFIXES = {"lidar": LIDAR_SUFFIXES, "imagery": IMAGERY_SUFFIXES, "osm": OSM_SUFFIXES, "traces": TRACE_SUFFIXES}


def _stem(path: Path, suffixes: tuple[str, ...]) -> str | None:
    if path.name.startswith("."):  # hidden and temp files (e.g. a writer's .x.tmp.tif)
        return None
    name = path.name.lower()
    for s in sorted(suffixes, key=len, reverse=True):
        if name.endswith(s):
            return path.name[: -len(s)]
    return None


def _folder(raw: Path, name: str) -> Path | None:
    """Case-insensitive sub-folder of the raw root (``OSM`` / ``osm``)."""
    exact = raw / name
    if exact.is_dir():
        return exact
    for p in raw.iterdir():
        if p.is_dir() and p.name.lower() == name.lower():
            return p
    return None


def find_sources(raw: str | Path) -> dict[str, dict[str, list[Path]]]:
    """Scene stem -> modality -> files, from the raw layout (traces match ``<scene>*.kml|gpx``)."""
    raw = Path(raw)
    if not raw.is_dir():
        raise InputError(f"{raw}: raw data folder not found")
    found: dict[str, dict[str, list[Path]]] = {}
    for mod in ("lidar", "imagery", "osm"):
        d = _folder(raw, FOLDERS[mod])
        if d is None:
            continue
        for p in sorted(d.iterdir()):
            stem = _stem(p, SUFFIXES[mod]) if p.is_file() or p.is_symlink() else None
            if stem:
                found.setdefault(stem, {}).setdefault(mod, []).append(p)
    d = _folder(raw, FOLDERS["traces"])
    if d is not None:
        stems = sorted(found, key=len, reverse=True)
        for p in sorted(d.iterdir()):
            stem = _stem(p, TRACE_SUFFIXES)
            if not stem:
                continue
            # longest scene stem that prefixes the file name (scene "a1" must not take "a10_x.gpx")
            owner = next((s for s in stems if stem == s), None) or next((s for s in stems if stem.startswith(s)), None)
            if owner is not None:
                found[owner].setdefault("traces", []).append(p)
    return found


def find_scenes(raw: str | Path, require: tuple[str, ...]) -> tuple[dict[str, Sources], dict[str, list[str]]]:
    """Scenes with every required modality, and the stems left out with what they lack."""
    require = tuple(dict.fromkeys(("lidar", *require)))
    scenes, skipped = {}, {}
    for stem, mods in sorted(find_sources(raw).items()):
        missing = [m for m in require if m not in mods]
        (skipped.__setitem__(stem, missing) if missing else scenes.__setitem__(stem, mods))
    return scenes, skipped


def one_file(paths: list[Path], mod: str, scene: str) -> Path:
    """The one file of a modality of a scene; InputError naming them when there are several."""
    if len(paths) > 1:
        names = ", ".join(p.name for p in paths)
        raise InputError(f"{paths[0].parent}: scene {scene} has several {mod} files ({names})")
    return paths[0]

