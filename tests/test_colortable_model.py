"""One colour-table model for every format, the colour file included: ``LabelTable.from_colorfile``
and ``LabelTable.from_file`` are one path and give identical tables, and a label's opacity is the
file's alpha times ``opacity`` in every format (docs/presets-and-colortables.md, "Opacity")."""

from __future__ import annotations

from pathlib import Path

import pytest

from voxray import LabelTable
from voxray.colortables import ColorTableEntry, read_colorfile, read_colortable
from voxray.io import read_colorfile as io_read_colorfile

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "data"

WRITTEN = {
    "plain.txt": "0,background,0,0,0\n1,red,255,0,0\n2,green,0,255,0\n",
    "alpha.txt": "0,background,0,0,0\n1,red,255,0,0,64\n2,green,0,255,0,200\n3,blue,0,0,255\n",
    "header.csv": "Name,ID,Red,Green,Blue,Alpha\nliver,3,200,100,50,255\nfat,4,1,2,3,0\nbone,5,9,9,9,51\n",
    "semicolons.txt": "0;bg;0;0;0\n7;\"a; b\";10;20;30;128\n",
    "spaces.txt": "0 bg 0 0 0\n9 'two words' 1 2 3\n",
}


def state(table: LabelTable) -> list:
    return [(label, table.names.get(label, ""), table.rgba(label), table._visible[label]) for label in table.labels()]


def colour_files(tmp_path: Path):
    for name, text in WRITTEN.items():
        (tmp_path / name).write_text(text)
        yield tmp_path / name
    yield EXAMPLES / "colorfile.txt"
    yield EXAMPLES / "CT_AVM_labels.txt"


@pytest.mark.parametrize("opacity", [1.0, 0.4])
@pytest.mark.parametrize("background", [0, None])
def test_both_entry_points_give_identical_tables(tmp_path, opacity, background):
    for path in colour_files(tmp_path):
        a = LabelTable.from_colorfile(path, opacity=opacity, background=background)
        b = LabelTable.from_file(path, format="colorfile", opacity=opacity, background=background)
        assert state(a) == state(b), path.name
        if path.suffix == ".txt" and path.name != "spaces.txt":  # content detection finds the colour file
            assert state(LabelTable.from_file(path, opacity=opacity, background=background)) == state(a), path.name


def test_frog_shared_colour_file_both_ways(shared_data):
    path = shared_data / "vtk-frogtissue-labels" / "colorfile.txt"
    assert state(LabelTable.from_colorfile(path, opacity=0.3)) == state(LabelTable.from_file(path, opacity=0.3))


def test_the_alpha_rule_with_values(tmp_path):
    """opacity x A / 255 where the line has A, opacity where it has none, 0 for the background."""
    path = tmp_path / "alpha.txt"
    path.write_text(WRITTEN["alpha.txt"])
    t = LabelTable.from_colorfile(path, opacity=0.5)
    assert t.rgba(1) == pytest.approx((1.0, 0.0, 0.0, 0.5 * 64 / 255), abs=1e-15)
    assert t.rgba(2) == pytest.approx((0.0, 1.0, 0.0, 0.5 * 200 / 255), abs=1e-15)
    assert t.rgba(3) == (0.0, 0.0, 1.0, 0.5)
    assert t.rgba(0)[3] == 0.0
    assert LabelTable.from_colorfile(path).rgba(1)[3] == pytest.approx(64 / 255, abs=1e-15)
    # with no background id, label 0 is an ordinary label: opacity, or opacity x A when it has A
    assert LabelTable.from_colorfile(path, opacity=0.5, background=None).rgba(0)[3] == 0.5
    with_a = tmp_path / "bg_alpha.txt"
    with_a.write_text("0,background,0,0,0,102\n1,red,255,0,0\n")
    assert LabelTable.from_colorfile(with_a, opacity=0.5, background=None).rgba(0)[3] == pytest.approx(0.2)


def test_the_same_alpha_in_every_format_gives_the_same_table(tmp_path):
    """A = 64 in a colour file, a Slicer table, an ITK-SNAP file (64/255) and a FreeSurfer LUT
    (T = 255 - 64): the same opacity 0.5 * 64/255."""
    files = {
        "colorfile": ("c.txt", "0,bg,0,0,0\n1,red,255,0,0,64\n"),
        "slicer": ("s.ctbl", "0 bg 0 0 0 0\n1 red 255 0 0 64\n"),
        "itksnap": ("i.txt", f'    0 0 0 0 0 0 0 "bg"\n    1 255 0 0 {64 / 255!r} 1 1 "red"\n'),
        "freesurfer": ("fLUT.txt", "0 bg 0 0 0 0\n1 red 255 0 0 191\n"),
    }
    tables = {}
    for fmt, (name, text) in files.items():
        (tmp_path / name).write_text(text)
        tables[fmt] = LabelTable.from_file(tmp_path / name, format=fmt, opacity=0.5)
    for fmt, table in tables.items():
        assert table.rgba(1) == pytest.approx((1.0, 0.0, 0.0, 0.5 * 64 / 255), abs=1e-12), fmt
        assert table.names[1] == "red", fmt


def test_the_colour_file_reads_into_the_one_model(tmp_path):
    path = tmp_path / "header.csv"
    path.write_text(WRITTEN["header.csv"])
    entries = read_colorfile(path)
    assert entries == read_colortable(path) == read_colortable(path, format="colorfile") == io_read_colorfile(path)
    assert entries == [
        ColorTableEntry(3, "liver", (200 / 255, 100 / 255, 50 / 255), 1.0),
        ColorTableEntry(4, "fat", (1 / 255, 2 / 255, 3 / 255), 0.0),
        ColorTableEntry(5, "bone", (9 / 255, 9 / 255, 9 / 255), 51 / 255),
    ]
    assert [e.line for e in entries] == [2, 3, 4]
    assert all(isinstance(e, ColorTableEntry) for e in entries)
