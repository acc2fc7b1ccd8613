"""Tests of ``voxray.batch`` / ``voxray batch``: a manifest of 40+ tiny volumes with bad rows on a
2-worker LocalCluster of processes, one worker killed mid-batch; every good output equals its
serial render bit for bit, every bad row is in the summary with its reason, a rerun skips all."""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import voxray
import voxray.io
from voxray.batch import MANIFEST_COLUMNS, ManifestError, _rgb8, read_manifest

distributed = pytest.importorskip("distributed")
PIL = pytest.importorskip("PIL.Image")
iio = pytest.importorskip("imageio.v3")

GOOD = 40


def _blob(n: int) -> np.ndarray:
    """A small volume of its own size (16-24 voxels a side) and contents."""
    size = 16 + n % 9
    z, y, x = np.mgrid[:size, :size, :size].astype(np.float32)
    c = size / 2 + (n % 3) - 1
    r = np.sqrt((x - c) ** 2 + (y - size / 2) ** 2 + (z - size / 2) ** 2)
    return np.clip(200 - 20 * r + 3 * n, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A folder of GOOD volumes (some with a label image), a colour file, and a manifest with
    bad rows among them; returns (manifest, {row: reason} of the bad rows)."""
    folder = tmp_path_factory.mktemp("dataset")
    (folder / "colors.txt").write_text("0,background,0,0,0\n1,core,250,128,114\n2,rim,90,200,90\n")
    (folder / "broken.txt").write_text("this is not, a colour table\n")
    rows = []
    for n in range(GOOD):
        vol = _blob(n)
        ext = ".nii.gz" if n % 4 == 0 else ".mha"
        voxray.io.write_image(folder / f"v{n:02d}{ext}", vol)
        row = {"volume": f"v{n:02d}{ext}", "size": "32x32", "azimuth": str(10 * n)}
        if n % 5 == 0:
            labels = (vol > 150).astype(np.uint8) + (vol > 190).astype(np.uint8)
            voxray.io.write_image(folder / f"l{n:02d}.mha", labels)
            row.update(labels=f"l{n:02d}.mha", colortable="colors.txt", cmap="gray")
        elif n % 3 == 0:
            row["preset"] = "ct-bone" if n % 2 else "mr-default"
        else:
            row["cmap"] = "viridis"
        row["views"] = {1: "still;montage", 2: "still;turntable"}.get(n % 8, "still")
        row["frames"] = "2"
        rows.append(row)
    bad = {  # a missing file, a broken colour table, bad values: (row, the reason the summary must give)
        "missing": ({"volume": "nowhere.mha", "cmap": "gray", "size": "32x32"}, "nowhere.mha"),
        "badtable": ({"volume": "v01.mha", "name": "badtable", "colortable": "broken.txt", "size": "32x32"},
                     "broken.txt"),
        "badsize": ({"volume": "v02.mha", "name": "badsize", "size": "32 by 32"}, "column 'size': bad value '32 by 32'"),
        "badview": ({"volume": "v03.mha", "name": "badview", "views": "still;hologram", "size": "32x32"},
                    "unknown view 'hologram'"),
        "nolabels": ({"volume": "v05.mha", "name": "nolabels", "labels": "l00.mha", "size": "32x32"},
                     "column 'labels' needs a 'colortable'"),
    }
    for at, (row, _) in zip((3, 11, 20, 29, 37), bad.values()):
        rows.insert(at, row)
    reasons = {number: reason for number, row in enumerate(rows, 1)
               for bad_row, reason in bad.values() if row is bad_row}
    columns = list(MANIFEST_COLUMNS)
    with open(folder / "manifest.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return folder / "manifest.csv", reasons


def _outputs(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if not p.name.startswith("index.")}


def test_batch_on_two_workers_survives_a_killed_worker(dataset, tmp_path):
    manifest, reasons = dataset
    serial = voxray.batch(manifest, tmp_path / "serial", workers=0)
    assert len(serial.done) == GOOD and sorted(f["row"] for f in serial.failed) == sorted(reasons)

    out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address="127.0.0.1:0",
                                  host="127.0.0.1") as cluster, distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        result: dict = {}
        runner = threading.Thread(target=lambda: result.update(r=voxray.batch(manifest, out, scheduler=client)))
        runner.start()
        killed = None
        deadline = time.monotonic() + 60
        while killed is None and runner.is_alive() and time.monotonic() < deadline:
            # Kill a worker while it renders a row, once a few rows are complete.
            if len(list(out.glob(".*.done.json"))) >= 4:
                busy = [w for w, keys in client.processing().items() if keys and w in pids]
                if busy:
                    killed = busy[0]
                    os.kill(pids[killed], signal.SIGKILL)
            time.sleep(0.005)
        runner.join(timeout=90)
        assert not runner.is_alive(), "the batch did not finish within 90 s after the kill"
        assert killed is not None, "the batch ended before a worker could be killed mid-batch"
        assert os.getpid() not in pids.values()
    r = result["r"]
    assert sorted(r.done) == sorted(serial.done)
    by_row = {f["row"]: f for f in r.failed}
    assert sorted(by_row) == sorted(reasons)
    for row, reason in reasons.items():
        assert reason in by_row[row]["error"], (row, by_row[row])
        assert by_row[row]["input"]
    # Every good output exists and is the serial render's bytes; no temporary is left behind.
    got, want = _outputs(out), _outputs(tmp_path / "serial")
    assert sorted(got) == sorted(want)
    assert [name for name in got if ".tmp" in name] == []
    assert all(got[name] == want[name] for name in want)
    assert sum(name.endswith(".montage.png") for name in got) == GOOD // 8
    # The index lists every row; the page shows a thumbnail per good row.
    with open(out / "index.csv", newline="") as f:
        listed = list(csv.DictReader(f))
    assert len(listed) == GOOD + len(reasons)
    assert sum(row["status"] == "failed" for row in listed) == len(reasons)
    page = (out / "index.html").read_text()
    assert page.count("<img ") == GOOD and "unknown view &#x27;hologram&#x27;" in page

    # A rerun skips every complete row (no cluster needed) and reports the bad ones again.
    again = voxray.batch(manifest, out, workers=2)
    assert again.done == [] and len(again.skipped) == GOOD and len(again.failed) == len(reasons)
    assert _outputs(out) == got


def test_batch_outputs_are_the_renders_they_name(dataset, tmp_path):
    manifest, _ = dataset
    folder = manifest.parent
    m = tmp_path / "one.json"
    m.write_text(json.dumps({"defaults": {"size": "32x24", "cmap": "viridis"}, "rows": [
        {"volume": str(folder / "v07.mha"), "azimuth": 30, "elevation": 10, "views": ["still", "turntable"], "frames": 4},
        {"volume": str(folder / "v05.mha"), "labels": str(folder / "l05.mha"), "colortable": str(folder / "colors.txt"),
         "cmap": "gray", "views": "montage"},
    ]}))
    r = voxray.batch(m, tmp_path / "out", workers=0)
    assert r.done == ["v07", "v05"] and r.failed == []
    vol = voxray.read(folder / "v07.mha")
    want = _rgb8(voxray.render(vol, size=(32, 24), azimuth=30, elevation=10, cmap="viridis", range=vol.range,
                               backend="cpu"))
    assert np.array_equal(np.asarray(PIL.open(tmp_path / "out" / "v07.png").convert("RGB")), want)
    assert iio.imread(tmp_path / "out" / "v07.turntable.gif", index=None).shape[:3] == (4, 24, 32)
    montage = np.asarray(PIL.open(tmp_path / "out" / "v05.montage.png").convert("RGB"))
    layers = [voxray.Layer(voxray.read(folder / "v05.mha"), cmap="gray", range=voxray.read(folder / "v05.mha").range),
              voxray.Layer(voxray.read(folder / "l05.mha"), labels=voxray.LabelTable.from_file(folder / "colors.txt"))]
    side = _rgb8(voxray.render(layers, size=(32, 24), azimuth=90, elevation=0, backend="cpu"))
    assert montage.shape == (24, 96, 3) and np.array_equal(montage[:, 32:64], side)
    assert not np.array_equal(montage[:, :32], montage[:, 64:])  # front and top differ


def test_a_changed_input_renders_again_on_its_own_cluster(dataset, tmp_path):
    manifest, _ = dataset
    folder = tmp_path / "in"
    folder.mkdir()
    for n in range(3):
        voxray.io.write_image(folder / f"c{n}.mha", _blob(n))
    m = folder / "m.csv"
    m.write_text("volume,cmap,size\n" + "".join(f"c{n}.mha,gray,32x32\n" for n in range(3)))
    out = tmp_path / "out"
    assert sorted(voxray.batch(m, out, workers=0).done) == ["c0", "c1", "c2"]
    before = (out / "c1.png").read_bytes()
    voxray.io.write_image(folder / "c1.mha", _blob(7))  # new contents, size and time
    r = voxray.batch(m, out, workers=1)  # a LocalCluster of its own, closed at the end
    assert r.done == ["c1"] and sorted(r.skipped) == ["c0", "c2"]
    assert (out / "c1.png").read_bytes() != before


def test_scene_template_rows(tmp_path):
    vol = _blob(3)
    voxray.io.write_image(tmp_path / "a.mha", vol)
    voxray.io.write_image(tmp_path / "b.mha", (vol > 150).astype(np.uint8))
    (tmp_path / "colors.txt").write_text("0,background,0,0,0\n1,core,250,128,114\n")
    (tmp_path / "t.json").write_text(json.dumps({"volumes": [
        {"path": "{volume}", "cmap": "bone", "range": [0, 255], "opacity": 0.3},
        {"path": "{labels}", "labels": "colors.txt", "label_opacity": 0.5}], "size": [16, 16]}))
    m = tmp_path / "m.csv"
    m.write_text("name,volume,labels,scene,size\nboth,a.mha,b.mha,t.json,32x32\nnolabels,a.mha,,t.json,32x32\n")
    r = voxray.batch(m, tmp_path / "out", workers=0)
    assert r.done == ["both"]
    assert r.failed[0]["row"] == 2 and "uses {labels} but the column 'labels' is empty" in r.failed[0]["error"]
    spec = json.loads((tmp_path / "t.json").read_text())
    spec["volumes"][0]["path"], spec["volumes"][1]["path"] = "a.mha", "b.mha"
    scene = voxray.Scene.from_dict(spec, base_dir=tmp_path)
    want = _rgb8(voxray.render(scene, size=(32, 32), azimuth=0.0, elevation=0.0, backend="cpu", threads=1))
    assert np.array_equal(np.asarray(PIL.open(tmp_path / "out" / "both.png").convert("RGB")), want)


@pytest.mark.parametrize("text, message", [
    ("volume,colour\na.mha,red\n", "unknown column 'colour'"),
    ("volume,cmap\n,gray\n", "row 1: the column 'volume' is empty"),
    ("volume,cmap\na.mha,gray,extra\n", "row 1 (line 2) has more cells than the header has columns"),
    ("volume\na.mha\na.nii.gz\n", "rows 1 and 2 both write outputs named 'a'"),
    ("volume,name\na.mha,../up\n", "name '../up' must be a plain file name"),
])
def test_bad_manifests_name_the_row_and_column(tmp_path, text, message):
    m = tmp_path / "m.csv"
    m.write_text(text)
    with pytest.raises(ManifestError) as info:
        voxray.batch(m, tmp_path / "out", workers=0)
    assert message in str(info.value) and str(m) in str(info.value)


def test_bad_json_manifests_and_arguments(tmp_path):
    m = tmp_path / "m.json"
    m.write_text('{"rows": [{"volume": "a.mha"}], "default": {}}')
    with pytest.raises(ManifestError, match="unknown key 'default'"):
        read_manifest(m)
    m.write_text('[{"volume": "a.mha"}, 3]')
    with pytest.raises(ManifestError, match="row 2 must be an object, got int"):
        read_manifest(m)
    with pytest.raises(ManifestError, match="no such manifest"):
        read_manifest(tmp_path / "none.csv")
    with pytest.raises(ManifestError, match="a manifest is .csv, .tsv or .json"):
        read_manifest(tmp_path / "m.txt")
    m.write_text('[{"volume": "a.mha"}]')
    with pytest.raises(voxray.VoxrayError, match="not both"):
        voxray.batch(m, tmp_path / "out", workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(voxray.VoxrayError, match=r"workers=-1 must be an integer >= 0"):
        voxray.batch(m, tmp_path / "out", workers=-1)


def test_cli_batch(tmp_path):
    from typer.testing import CliRunner

    from voxray.cli import app

    voxray.io.write_image(tmp_path / "a.mha", _blob(1))
    m = tmp_path / "m.csv"
    m.write_text("volume,cmap,size\na.mha,gray,32x32\nb.mha,gray,32x32\n")
    result = CliRunner().invoke(app, ["batch", str(m), "-o", str(tmp_path / "out"), "--workers", "0"])
    assert result.exit_code == 1, result.output
    assert "1 rendered, 0 already complete, 1 failed" in result.output
    assert f"row 2 (b.mha): {tmp_path / 'b.mha'}" in result.output
    assert (tmp_path / "out" / "a.png").is_file() and (tmp_path / "out" / "index.html").is_file()
    result = CliRunner().invoke(app, ["batch", str(m), "-o", str(tmp_path / "out"), "--workers", "1",
                                      "--scheduler", "tcp://127.0.0.1:1"])
    assert result.exit_code == 2 and "not both" in result.output
