"""Scene-level splits: disjoint footprints, reproducible seeds, pinned split files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shapely.geometry import box

from lightning_trav import InputError
from lightning_trav.data.training.splits import (
    footprint_groups,
    load_split_file,
    make_splits,
    scene_entries,
    scene_split,
    split_ids,
    write_split_file,
)


def test_make_splits_partitions_and_is_reproducible() -> None:
    ids = [f"s{i:02d}" for i in range(10)]
    a = make_splits(ids, val_fraction=0.2, test_fraction=0.2, seed=3)
    b = make_splits(list(reversed(ids)), val_fraction=0.2, test_fraction=0.2, seed=3)
    assert a == b  # listing order does not matter, the seed does
    assert sorted(a["train"] + a["val"] + a["test"]) == ids
    assert len(a["test"]) == 2 and len(a["val"]) == 2 and len(a["train"]) == 6
    assert not set(a["train"]) & set(a["val"]) and not set(a["train"]) & set(a["test"])
    others = [make_splits(ids, seed=s)["test"] for s in range(6)]
    assert len({tuple(o) for o in others}) > 1  # the seed changes the split


@pytest.mark.parametrize("n, sizes", [(1, (1, 0, 0)), (2, (1, 1, 0)), (3, (1, 1, 1)), (4, (2, 1, 1))])
def test_make_splits_small_counts(n: int, sizes: tuple[int, int, int]) -> None:
    s = make_splits([f"s{i}" for i in range(n)])
    assert (len(s["train"]), len(s["val"]), len(s["test"])) == sizes


def test_overlapping_footprints_stay_together() -> None:
    entries = [
        {"id": "a", "bounds": (0, 0, 10, 10), "crs": "EPSG:32610"},
        {"id": "b", "bounds": (5, 5, 15, 15), "crs": "EPSG:32610"},  # overlaps a
        {"id": "c", "bounds": (14, 14, 20, 20), "crs": "EPSG:32610"},  # overlaps b: chain a-b-c
        {"id": "d", "bounds": (10, -10, 20, 0), "crs": "EPSG:32610"},  # touches a at a corner only
        {"id": "e", "bounds": (0, 0, 10, 10), "crs": "EPSG:32611"},  # other CRS: not compared
    ]
    groups = sorted(sorted(g) for g in footprint_groups(entries))
    assert groups == [["a", "b", "c"], ["d"], ["e"]]
    for seed in range(5):
        s = make_splits([e["id"] for e in entries], seed=seed, groups=footprint_groups(entries))
        where = {i: k for k, v in s.items() for i in v}
        assert where["a"] == where["b"] == where["c"]


def test_split_footprints_do_not_intersect(prepared_scenes: Path) -> None:
    entries = {e["id"]: e for e in scene_entries(prepared_scenes)}
    s = split_ids(prepared_scenes, seed=0)
    assert all(s[k] for k in ("train", "val", "test"))
    shapes = {k: [box(*entries[i]["bounds"]) for i in v] for k, v in s.items()}
    for a, b in (("train", "val"), ("train", "test"), ("val", "test")):
        for p in shapes[a]:
            for q in shapes[b]:
                assert p.intersection(q).area == 0.0
    dirs = scene_split(prepared_scenes, "test", seed=0)
    assert [d.name for d in dirs] == s["test"] and all((d / "meta.json").exists() for d in dirs)


def test_split_file_pins_the_split(prepared_scenes: Path, tmp_path: Path) -> None:
    f = write_split_file(tmp_path / "split.json", {"train": ["s00", "s01"], "val": ["s02"], "test": ["s03"]})
    assert load_split_file(f)["test"] == ["s03"]
    assert [d.name for d in scene_split(prepared_scenes, "train", split_file=f, seed=99)] == ["s00", "s01"]
    assert [d.name for d in scene_split(prepared_scenes, "test", split_file=f)] == ["s03"]


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "not valid JSON"),
        (json.dumps({"train": ["s00"], "test": ["s00"]}), "both 'train' and 'test'"),
        (json.dumps({"train": "s00"}), "must be a list"),
        (json.dumps({"training": ["s00"]}), "expected an object"),
    ],
)
def test_bad_split_files(tmp_path: Path, content: str, message: str) -> None:
    f = tmp_path / "split.json"
    f.write_text(content)
    with pytest.raises(InputError, match=message):
        load_split_file(f)


def test_split_file_with_unknown_scene(prepared_scenes: Path, tmp_path: Path) -> None:
    f = tmp_path / "split.json"
    f.write_text(json.dumps({"train": ["s00", "nowhere"]}))
    with pytest.raises(InputError, match="nowhere"):
        scene_split(prepared_scenes, "train", split_file=f)
    with pytest.raises(InputError, match="split file not found"):
        scene_split(prepared_scenes, "train", split_file=tmp_path / "absent.json")


def test_every_site_with_three_groups_is_in_every_split() -> None:
    # site A: 6 scenes, two of them overlapping (one group); site B: 3 scenes; C, D: one scene each
    entries = [{"id": f"a{i}", "bounds": (100.0 * i, 0, 100.0 * i + 50, 50), "crs": "EPSG:32610"} for i in range(6)]
    entries[1]["bounds"] = (20.0, 20.0, 70.0, 70.0)  # overlaps a0
    entries += [{"id": f"b{i}", "bounds": (100.0 * i, 1000, 100.0 * i + 50, 1050), "crs": "EPSG:32610"}
                for i in range(3)]
    entries += [{"id": c, "bounds": (5000.0 + k, 0, 5001.0 + k, 1), "crs": "EPSG:32610"} for k, c in enumerate("cd")]
    sites = {e["id"]: e["id"][0].upper() for e in entries}
    groups = footprint_groups(entries)
    for seed in range(8):
        s = make_splits([e["id"] for e in entries], seed=seed, groups=groups, sites=sites)
        assert sorted(s["train"] + s["val"] + s["test"]) == sorted(sites)
        where = {i: k for k, v in s.items() for i in v}
        assert where["a0"] == where["a1"]  # footprints stay disjoint across splits
        for site in "AB":
            assert {where[i] for i in sites if sites[i] == site} == {"train", "val", "test"}
        assert s == make_splits([e["id"] for e in reversed(entries)], seed=seed, groups=groups, sites=sites)
    # without sites the split is the old pooled one
    assert make_splits([e["id"] for e in entries], seed=1, groups=groups) == make_splits(
        [e["id"] for e in entries], seed=1, groups=groups, sites={})


def test_split_ids_reads_sites_from_the_index(prepared_scenes: Path, tmp_path: Path) -> None:
    import shutil

    root = tmp_path / "scenes"
    shutil.copytree(prepared_scenes, root)
    idx = json.loads((root / "index.json").read_text())
    for k, e in enumerate(idx["scenes"]):
        e["site"] = "x" if k < 3 else "y"
    (root / "index.json").write_text(json.dumps(idx))
    x = [e["id"] for e in idx["scenes"][:3]]
    for seed in range(8):  # site x (3 scenes) is in train, val and test whatever the seed
        s = split_ids(root, seed=seed)
        assert {k for k, v in s.items() for i in v if i in x} == {"train", "val", "test"}
