"""Sites: from a sites file (CSV, JSON) or by clustering scene centres; recorded by `prepare`."""

from __future__ import annotations

import json

import pytest

from lightning_trav import InputError
from lightning_trav.data.prepare.cli import cli
from lightning_trav.data.prepare.sites import assign_sites, cluster_sites, haversine_km, read_sites_file
from lightning_trav.data.scene import read_meta
from tests.data.test_prepare import write_scene


def test_sites_file_csv_and_json(tmp_path):
    c = tmp_path / "sites.csv"
    c.write_text("scene,site\na1,north\n# a comment\na2 , south\n\n")
    assert read_sites_file(c) == {"a1": "north", "a2": "south"}
    j = tmp_path / "sites.json"
    j.write_text(json.dumps({"a1": "north", "a2": "north"}))
    assert read_sites_file(j) == {"a1": "north", "a2": "north"}


@pytest.mark.parametrize("name, text, message", [
    ("s.csv", "a1,north,extra\n", "expected 'stem,site'"),
    ("s.csv", "a1,north\na1,south\n", "two sites"),
    ("s.csv", "", "no 'stem,site' rows"),
    ("s.json", "[1, 2]", "JSON object"),
    ("s.json", "{bad", "not valid JSON"),
])
def test_bad_sites_file(tmp_path, name, text, message):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(InputError, match=message):
        read_sites_file(p)


def test_clustering_links_chains_within_the_radius():
    # a-b 15 km apart, b-c 15 km (a-c 30 km: one site by the chain), d 200 km away
    deg_km = haversine_km(0.0, 45.0, 1.0, 45.0)
    centres = {"a": (0.0, 45.0), "b": (15 / deg_km, 45.0), "c": (30 / deg_km, 45.0), "d": (200 / deg_km, 45.0)}
    sites = cluster_sites(centres, radius_km=20.0)
    assert sites["a"] == sites["b"] == sites["c"] != sites["d"]
    assert sites["d"].startswith("site_45.00_")
    tight = cluster_sites(centres, radius_km=10.0)
    assert len(set(tight.values())) == 4
    with pytest.raises(InputError, match="no site for scene"):
        assign_sites({"a": {}, "z": {}}, {"a": "x"})


def test_prepare_records_sites(tmp_path, capsys):
    raw = tmp_path / "raw"
    for sid, k in (("n1", 0), ("n2", 1), ("far", 30)):  # n1-n2 1.2 km apart, far 36 km away
        write_scene(raw, sid, k, osm=False, traces=None)
    out = tmp_path / "scenes"
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar", "--no-progress"]) == 0
    sites = {s: read_meta(out / s).site for s in ("n1", "n2", "far")}
    assert sites["n1"] == sites["n2"] != sites["far"] and all(sites.values())
    idx = {e["id"]: e["site"] for e in json.loads((out / "index.json").read_text())["scenes"]}
    assert idx == sites
    # a sites file overrides the clustering on a fresh folder; a scene missing from it fails first
    f = tmp_path / "sites.csv"
    f.write_text("n1,valley\nn2,valley\nfar,valley\n")
    out2 = tmp_path / "scenes2"
    assert cli(["--raw", str(raw), "--out", str(out2), "--require", "lidar", "--no-progress", "--sites", str(f)]) == 0
    assert {read_meta(out2 / s).site for s in ("n1", "n2", "far")} == {"valley"}
    f.write_text("n1,valley\n")
    capsys.readouterr()
    out3 = tmp_path / "scenes3"
    assert cli(["--raw", str(raw), "--out", str(out3), "--require", "lidar", "--no-progress", "--sites", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "no site for scene(s) far, n2" in err and not out3.exists()


@pytest.mark.parametrize("name", ["sites.csv", "sites.json"])
def test_sites_file_not_utf8_is_one_line(tmp_path, capsys, name):
    # before: UnicodeDecodeError traceback, exit 1
    f = tmp_path / name
    f.write_bytes(b"a1,K\xf6ln\n" if name.endswith(".csv") else b'{"a1": "K\xf6ln"}')
    (tmp_path / "raw").mkdir()
    out = tmp_path / "scenes"
    assert cli(["--raw", str(tmp_path / "raw"), "--out", str(out), "--no-progress", "--sites", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {f}: not UTF-8 text (byte 0xf6 at offset {4 if name.endswith('.csv') else 9}); "
                   f"save the sites file as UTF-8"], err
    assert not out.exists()
