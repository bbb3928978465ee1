"""Scene-level train/val/test splits, reproducible from a seed or pinned by a split file (no torch).

Every scene goes to exactly one split. Scenes whose footprints intersect (same CRS, overlapping
bounds in ``index.json``) are grouped and assigned together, so no ground is shared between
training and evaluation; every site (``data/prepare/sites.py``) with three or more such groups puts
groups in train, val and test, so each test site has training scenes of its own. A split file
is JSON ``{"train": [ids], "val": [ids], "test": [ids]}``; ``benchmark --split test`` reads the
same file through :func:`scene_split`.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.scene import INDEX_FILE, list_scenes, read_index, read_meta

SPLITS = ("train", "val", "test")


def _allocate(groups: list[list[str]], val_fraction: float, test_fraction: float,
              rng: np.random.Generator) -> dict[str, list[list[str]]]:
    """Groups to test / val / train by a random permutation.

    With three or more groups, test and val get at least one each and train keeps the rest; with
    two, one goes to val and none to test; with one, everything is training data.
    """
    order = rng.permutation(len(groups))
    n = len(groups)
    if n >= 3:
        n_test = min(max(1, round(test_fraction * n)), n - 2) if test_fraction > 0 else 0
        n_val = min(max(1, round(val_fraction * n)), n - 1 - n_test) if val_fraction > 0 else 0
    elif n == 2:
        n_test, n_val = 0, (1 if val_fraction > 0 else 0)
    else:
        n_test, n_val = 0, 0
    picked = [groups[i] for i in order]
    return {"test": picked[:n_test], "val": picked[n_test : n_test + n_val], "train": picked[n_test + n_val :]}


def make_splits(
    scene_ids: list[str],
    val_fraction: float = 0.2,
    test_fraction: float = 0.2,
    seed: int = 0,
    groups: list[list[str]] | None = None,
    sites: dict[str, str] | None = None,
) -> dict[str, list[str]]:
    """Assign scene ids (or groups of ids that must stay together) to train/val/test by seed.

    Every site (``sites``: id -> site; a group takes its first id's site) with three or more
    groups is split on its own, so it has scenes in train, val and test and a test site always
    has training scenes; the groups of smaller sites (and of scenes without a site) are pooled
    and split together. Within each part: with three or more groups, test and val get at least
    one group each and train keeps the rest; with two, one goes to val and none to test; with
    one, everything is training data.
    """
    ids = sorted(set(scene_ids))
    if groups is None:
        groups = [[s] for s in ids]
    else:
        groups = [sorted(g) for g in groups if g]
        covered = sorted(s for g in groups for s in g)
        if covered != ids:
            raise ValueError("groups must partition scene_ids exactly")
    # Sort first so the result depends on the ids and the seed only, not on listing order.
    groups = sorted(groups, key=lambda g: g[0])
    by_site: dict[str, list[list[str]]] = {}
    for g in groups:
        by_site.setdefault((sites or {}).get(g[0]) or "", []).append(g)
    own = sorted(s for s, gs in by_site.items() if s and len(gs) >= 3)
    pooled = [g for g in groups if ((sites or {}).get(g[0]) or "") not in own]
    parts = [_allocate(pooled, val_fraction, test_fraction, np.random.default_rng(seed))] if pooled else []
    for site in own:  # a seed of its own per site: adding a site does not reshuffle the others
        rng = np.random.default_rng([seed, zlib.crc32(site.encode())])
        parts.append(_allocate(by_site[site], val_fraction, test_fraction, rng))
    return {k: sorted(s for p in parts for g in p[k] for s in g) for k in SPLITS}


def load_split_file(path: str | Path) -> dict[str, list[str]]:
    """Read and check a split file: lists of scene ids under train/val/test, pairwise disjoint."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: split file not found")
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(raw, dict) or not set(raw) <= set(SPLITS) or not raw:
        raise InputError(f"{path}: expected an object with keys among {list(SPLITS)}")
    out: dict[str, list[str]] = {}
    for name in SPLITS:
        ids = raw.get(name, [])
        if not isinstance(ids, list) or not all(isinstance(s, str) for s in ids):
            raise InputError(f"{path}: '{name}' must be a list of scene ids (strings)")
        out[name] = list(ids)
    seen: dict[str, str] = {}
    for name in SPLITS:
        for s in out[name]:
            if s in seen and seen[s] != name:
                raise InputError(f"{path}: scene '{s}' is listed in both '{seen[s]}' and '{name}'")
            seen[s] = name
    return out


def write_split_file(path: str | Path, splits: dict[str, list[str]]) -> Path:
    """Write a split file (to pin a seeded split for later runs and the benchmark)."""
    from lightning_trav.geo.raster_io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({k: list(splits.get(k, [])) for k in SPLITS}, indent=2))
    return path


def scene_entries(scenes_root: str | Path) -> list[dict]:
    """One dict per prepared scene: id, path, bounds, crs, labeled, site (from index.json or meta.json)."""
    root = Path(scenes_root)
    if not root.exists():
        raise InputError(f"{root}: scenes folder not found")
    idx = root / INDEX_FILE
    if idx.exists():
        out = []
        for e in read_index(root):  # paths validated: each a folder directly under the root
            out.append(
                {
                    "id": str(e.get("id", e["path"].name)),
                    "path": e["path"],
                    "bounds": tuple(e.get("bounds") or ()),
                    "crs": str(e.get("crs", "")),
                    "labeled": bool(e.get("labeled", True)),
                    "site": e.get("site"),
                }
            )
        return out
    out = []
    for d in list_scenes(root):
        meta = read_meta(d)
        grid = meta.scene_grid
        out.append(
            {
                "id": meta.scene_id,
                "path": d,
                "bounds": grid.bounds,
                "crs": grid.crs.to_string(),
                "labeled": meta.labeled,
                "site": meta.site,
            }
        )
    return out


def _boxes_intersect(a: tuple, b: tuple) -> bool:
    """True where two (left, bottom, right, top) boxes share interior area."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def footprint_groups(entries: list[dict]) -> list[list[str]]:
    """Group scene ids whose footprints intersect (connected components; same CRS only)."""
    parent = {e["id"]: e["id"] for e in entries}

    def find(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, a in enumerate(entries):
        for b in entries[i + 1 :]:
            comparable = len(a["bounds"]) == 4 and len(b["bounds"]) == 4 and a["crs"] == b["crs"]
            if comparable and _boxes_intersect(a["bounds"], b["bounds"]):
                parent[find(a["id"])] = find(b["id"])
    groups: dict[str, list[str]] = {}
    for e in entries:
        groups.setdefault(find(e["id"]), []).append(e["id"])
    return list(groups.values())


def split_ids(
    scenes_root: str | Path,
    split_file: str | Path | None = None,
    seed: int = 0,
    val_fraction: float = 0.2,
    test_fraction: float = 0.2,
) -> dict[str, list[str]]:
    """All three splits of a scenes folder: from the split file if given, else seeded.

    Seeded splits use labeled scenes only (unlabeled scenes carry no supervision and no
    human routes to benchmark against); a split file may name any scene in the folder.
    """
    entries = scene_entries(scenes_root)
    known = {e["id"] for e in entries}
    if split_file is not None:
        splits = load_split_file(split_file)
        for name in SPLITS:
            missing = [s for s in splits[name] if s not in known]
            if missing:
                raise InputError(
                    f"{split_file}: scene(s) {missing} in '{name}' not found under {scenes_root}"
                )
        return splits
    labeled = [e for e in entries if e["labeled"]]
    return make_splits(
        [e["id"] for e in labeled],
        val_fraction=val_fraction,
        test_fraction=test_fraction,
        seed=seed,
        groups=footprint_groups(labeled),
        sites={e["id"]: e["site"] for e in labeled if e.get("site")},
    )


def scene_split(
    scenes_root: str | Path,
    split: str,
    split_file: str | Path | None = None,
    seed: int = 0,
    val_fraction: float = 0.2,
    test_fraction: float = 0.2,
) -> list[Path]:
    """Scene folders of one split ('train', 'val', 'test', or 'all' for every prepared scene)."""
    entries = scene_entries(scenes_root)
    by_id = {e["id"]: e["path"] for e in entries}
    if split == "all":
        return [e["path"] for e in entries]
    if split not in SPLITS:
        raise InputError(f"split '{split}': expected one of {[*SPLITS, 'all']}")
    ids = split_ids(scenes_root, split_file, seed, val_fraction, test_fraction)[split]
    return [by_id[s] for s in ids]
