"""Label colour tables: the four formats on real tables, label selection, fallback colours, bad input.

The real tables are the VTK frog's colour file and the D99 macaque atlas's label table from the
shared data; each is written in every format, the written text is checked line by line against
what the format's own software writes, and read back into an equal table.
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path
from typing import Dict, List

import numpy as np
import pytest

import voxray
from voxray import ColorFileError, LabelTable, VoxrayError
from voxray.colortables import FORMATS, ColorTableEntry, detect_format, read_colortable, write_colortable

FROG_COLORS = "vtk-frogtissue-labels/colorfile.txt"
FROG = "vtk-frogtissue-labels/frogtissue.mhd"
D99_LABELS = "d99-macaque-atlas/D99_v2.0_labels_semicolon.txt"

# The file name each format is written under; ".txt" names make the reader detect the content.
NAMES = {"colorfile": "frog.csv", "slicer": "frog.ctbl", "itksnap": "frog_itksnap.txt",
         "freesurfer": "FrogColorLUT.txt"}


@pytest.fixture(scope="module")
def frog_table(shared_data) -> LabelTable:
    return LabelTable.from_file(shared_data / FROG_COLORS)


def d99_table(shared_data: Path) -> LabelTable:
    """The D99 atlas's labels (id;abbreviation;full name;...) with fallback colours as 0-255 values."""
    names: Dict[int, str] = {}
    with open(shared_data / D99_LABELS, newline="", encoding="utf-8") as f:
        for row in csv.reader(f, delimiter=";"):
            names[int(row[0])] = row[2].strip()
    colors = {i: tuple(round(c * 255) for c in LabelTable.fallback_color(i)) for i in names}
    return LabelTable(colors, names=names, scale=255)


def table_state(table: LabelTable) -> list:
    return [(label, table.names.get(label, ""), table.rgba(label)) for label in table.labels()]


def assert_same_table(a: LabelTable, b: LabelTable, *, names=lambda n: n, alpha_tol: float = 0.0) -> None:
    assert a.labels() == b.labels()
    for label in a.labels():
        assert names(a.names.get(label, "")) == b.names.get(label, ""), label
        ra, rb = a.rgba(label), b.rgba(label)
        assert ra[:3] == pytest.approx(rb[:3], abs=1e-12), label
        assert ra[3] == pytest.approx(rb[3], abs=alpha_tol), label


# --------------------------------------------------------------------------
# the frog colour file
# --------------------------------------------------------------------------


def test_frog_colorfile_values(shared_data, frog_table):
    t = frog_table
    assert t.labels() == tuple(range(16))
    assert t.names[10] == "liver" and t.names[13] == "skeleton"
    assert t.rgba(10) == (1.0, 192 / 255, 203 / 255, 1.0)
    assert t.rgba(1) == (250 / 255, 128 / 255, 114 / 255, 1.0)
    assert t.rgba(0)[3] == 0.0  # background hidden
    # the same table as the existing reader gives
    assert table_state(t) == table_state(LabelTable.from_colorfile(shared_data / FROG_COLORS))


# One line of each written file, as the format's own software writes it: Slicer
# (`id name r g b a`), ITK-SNAP (SaveToFile's column widths), FreeSurfer (T = 255 - alpha = 0),
# the colour file (index,name,R,G,B).
EXPECTED_LINE = {
    "colorfile": "10,liver,255,192,203",
    "slicer": "10 liver 255 192 203 255",
    "itksnap": '   10   255  192  203        1  1  1    "liver"',
    "freesurfer": "10  liver                                    255 192 203   0",
}
EXPECTED_BACKGROUND = {
    "colorfile": "0,background,0,0,0",
    "slicer": "0 background 0 0 0 0",
    "itksnap": '    0     0    0    0        0  0  0    "background"',
    "freesurfer": "0   background                                 0   0   0 255",
}


@pytest.mark.parametrize("fmt", FORMATS)
def test_frog_written_in_each_format_and_read_back(shared_data, frog_table, tmp_path, fmt):
    path = tmp_path / NAMES[fmt]
    frog_table.to_file(path, format=fmt if fmt == "itksnap" else None)
    lines = path.read_text().splitlines()
    assert EXPECTED_LINE[fmt] in lines
    assert EXPECTED_BACKGROUND[fmt] in lines
    assert len([ln for ln in lines if ln and not ln.startswith("#")]) == 16
    assert detect_format(path) == fmt
    if fmt == "colorfile":  # byte for byte the file it was read from
        assert path.read_text() == (shared_data / FROG_COLORS).read_text()
    back = LabelTable.from_file(path)
    assert_same_table(frog_table, back)
    assert table_state(back) == table_state(frog_table)
    # and the same again through a second round trip in another format
    other = FORMATS[(FORMATS.index(fmt) + 1) % len(FORMATS)]
    again = tmp_path / ("again_" + NAMES[other])
    back.to_file(again, format=other)
    assert table_state(LabelTable.from_file(again, format=other)) == table_state(frog_table)


@pytest.mark.parametrize("fmt", FORMATS)
def test_opacity_and_visibility_round_trip(frog_table, tmp_path, fmt):
    t = frog_table.copy().set_opacity("liver", 0.4).set_opacity(3, 0.0).hide("lung")
    path = tmp_path / NAMES[fmt]
    t.to_file(path, format=fmt)
    back = LabelTable.from_file(path, format=fmt)
    assert_same_table(t, back, alpha_tol=0.5 / 255 + 1e-9)
    assert back.rgba(10)[3] == pytest.approx(0.4, abs=0.5 / 255)
    assert back.rgba(11)[3] == 0.0 and back.rgba(3)[3] == 0.0
    if fmt == "itksnap":  # ITK-SNAP keeps a hidden label's opacity: VIS 0, -A- 1
        assert '   11   176  224  230        1  0  0    "lung"' in path.read_text().splitlines()
        assert back._opacity[11] == 1.0 and back._visible[11] is False
    if fmt == "colorfile":  # the A column appears once a label is not opaque
        assert "10,liver,255,192,203,102" in path.read_text().splitlines()


def test_from_file_opacity_multiplies_the_files_alpha(tmp_path):
    path = tmp_path / "t.ctbl"
    path.write_text("# Color table file t.ctbl\n0 bg 0 0 0 0\n1 a 255 0 0 255\n2 b 0 255 0 51\n")
    t = LabelTable.from_file(path, opacity=0.5)
    assert t.rgba(1) == (1.0, 0.0, 0.0, 0.5)
    assert t.rgba(2)[3] == pytest.approx(0.5 * 51 / 255)
    assert t.default_opacity == 0.5  # what ids missing from the table get


# --------------------------------------------------------------------------
# the D99 atlas table: 368 labels, names with spaces and commas
# --------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
def test_d99_atlas_table_round_trip(shared_data, tmp_path, fmt):
    t = d99_table(shared_data)
    assert len(t) == 369  # 368 labels + the background 0
    assert t.names[13] == "ventral anterior nucleus, parvicellular division"
    path = tmp_path / {"colorfile": "d99.csv", "slicer": "d99.ctbl", "itksnap": "d99.label.txt",
                       "freesurfer": "D99LUT.txt"}[fmt]
    t.to_file(path, format=fmt)
    assert detect_format(path) == fmt
    back = LabelTable.from_file(path)
    if fmt in ("colorfile", "itksnap"):  # names kept as they are (CSV quoting / ITK-SNAP quotes)
        assert_same_table(t, back, names=lambda n: n or "")
        assert back.names[13] == "ventral anterior nucleus, parvicellular division"
    else:  # Slicer and FreeSurfer names hold no spaces: written with "_" (Slicer's convention)
        assert_same_table(t, back, names=lambda n: n.replace(" ", "_") if n else "label_0")
        assert back.names[13] == "ventral_anterior_nucleus,_parvicellular_division"
    text = path.read_text()
    r, g, b = (round(c * 255) for c in LabelTable.fallback_color(522))
    line = {"colorfile": f"522,retroinsula,{r},{g},{b}", "slicer": f"522 retroinsula {r} {g} {b} 255",
            "itksnap": f"  522 {r:>5} {g:>4} {b:>4}        1  1  1    \"retroinsula\"",
            "freesurfer": f"522 {'retroinsula':<40} {r:>3} {g:>3} {b:>3}   0"}[fmt]
    assert line in text.splitlines()


# --------------------------------------------------------------------------
# real-world snippets of the other tools' files
# --------------------------------------------------------------------------


def test_freesurfer_lut_snippet(tmp_path):
    # Lines of FreeSurferColorLUT.txt ($Id: FreeSurferColorLUT.txt,v 1.105): T = 0 is opaque.
    path = tmp_path / "FreeSurferColorLUT.txt"
    path.write_text("#$Id: FreeSurferColorLUT.txt,v 1.105 2015/07/29 18:23:03 greve Exp $\n"
                    "#No. Label Name:                            R   G   B   A\n"
                    "0   Unknown                                 0   0   0   0\n"
                    "17  Left-Hippocampus                        220 216 20  0\n"
                    "\n"
                    "# 75/76 removed. duplicates of 4/43\n"
                    "192 Corpus_Callosum                         250 255 50  0\n"
                    "999 Half-Transparent                        10  20  30  128 5\n")
    entries = read_colortable(path)
    assert [e.index for e in entries] == [0, 17, 192, 999]
    assert entries[1] == ColorTableEntry(17, "Left-Hippocampus", (220 / 255, 216 / 255, 20 / 255), 1.0)
    assert entries[1].line == 4
    assert entries[3].alpha == pytest.approx(127 / 255)  # alpha = 255 - T
    t = LabelTable.from_file(path, opacity=0.5)
    assert t.rgba(17) == (220 / 255, 216 / 255, 20 / 255, 0.5)


def test_itksnap_snippet(tmp_path):
    # As ITK-SNAP's SaveToFile writes it (the "transparency" column is read as opacity).
    path = tmp_path / "labels.txt"
    path.write_text("################################################\n"
                    "# ITK-SnAP Label Description File\n"
                    "################################################\n"
                    '    0     0    0    0        0  0  0    "Clear Label"\n'
                    '    1   255    0    0        1  1  1    "Label 1"\n'
                    '    2     0  255    0      0.5  1  1    "left ventricle"\n'
                    '    5     0    0  255        1  0  0    "hidden one"\n')
    t = LabelTable.from_file(path)
    assert t.names == {0: "Clear Label", 1: "Label 1", 2: "left ventricle", 5: "hidden one"}
    assert t.rgba(1) == (1.0, 0.0, 0.0, 1.0)
    assert t.rgba(2) == (0.0, 1.0, 0.0, 0.5)
    assert t.rgba(5)[3] == 0.0


def test_slicer_snippet_with_ticks_and_fractional_values(tmp_path):
    path = tmp_path / "colors.txt"
    path.write_text("# Color table file /tmp/GenericColors.txt\n# 3 values\n0 Background 0 0 0 0\n"
                    "1 'tissue' 127.5 174 127.5 255\n2 bone 241 214 145 255\n")
    entries = read_colortable(path)
    assert entries[1].name == "tissue" and entries[1].rgb == (0.5, 174 / 255, 0.5)


# --------------------------------------------------------------------------
# only(): a subset of labels; fallback colours
# --------------------------------------------------------------------------


def test_only_by_ids_and_names(frog_table):
    t = frog_table.only(ids=[1, 20], names=["*INTESTINE", "l?ver"])
    visible = [label for label in t.labels() if t.rgba(label)[3] > 0]
    assert visible == [1, 9, 10, 20]
    assert t.rgba(20)[:3] == LabelTable.fallback_color(20)  # an id the table lacks: its fallback colour
    assert t.missing == "hide"
    assert frog_table.rgba(2)[3] == 1.0 and 20 not in frog_table.labels()  # the original is untouched


def test_only_renders_just_those_labels(shared_data, frog_table):
    vol = voxray.read(shared_data / FROG)
    kw = dict(size=(96, 72), azimuth=30, elevation=20, background=None)
    full = np.asarray(voxray.render(vol, labels=frog_table, **kw))
    liver = np.asarray(voxray.render(vol, labels=frog_table.only(names="liver"), **kw))
    drawn = liver[..., 3] > 0
    assert 50 < drawn.sum() < (full[..., 3] > 0).sum()
    # unshaded, classify-first: every drawn pixel has the liver's colour (255, 192, 203)
    assert np.abs(liver[drawn][:, :3].astype(int) - [255, 192, 203]).max() <= 2


def test_fallback_color_is_what_the_renderer_draws():
    # A 5-voxel-thick slab of id 7 (not in the table), opaque, seen face on through the middle.
    a = np.zeros((5, 9, 9), np.uint8)
    a[:, 2:7, 2:7] = 7
    vol = voxray.Volume(a)
    # The table lists 0 and 7's neighbour 3 (a table listing no id of the volume is refused).
    table = LabelTable({3: (1, 0, 0)}, opacity=1.0, background=0)
    a[0, 0, 0] = 3
    vol = voxray.Volume(a)
    img = np.asarray(voxray.render(vol, labels=table, size=(9, 9), parallel=True, interpolation="nearest"))
    expected = [round(c * 255) for c in LabelTable.fallback_color(7)]
    assert img[4, 4, :3].tolist() == expected
    assert LabelTable.fallback_color(7) != LabelTable.fallback_color(8)
    hidden = LabelTable({3: (1, 0, 0)}, missing="hide")
    assert np.asarray(voxray.render(vol, labels=hidden, size=(9, 9), parallel=True))[4, 4, :3].tolist() == [0, 0, 0]


def test_only_bad_names_list_close_ones(frog_table):
    with pytest.raises(VoxrayError, match=r"no label name matches 'livr'.*closest names: liver"):
        frog_table.only(names="livr")
    with pytest.raises(VoxrayError, match="'nothing'.*names: background, blood, brain"):
        frog_table.only(names=["liver", "nothing"])
    with pytest.raises(VoxrayError, match="give ids=, names= or both"):
        frog_table.only()


# --------------------------------------------------------------------------
# bad input: the line, the field and the value; both lines of a duplicate
# --------------------------------------------------------------------------

BAD = [
    ("slicer", "t.ctbl", "0 bg 0 0 0 0\n1 a 10 20 30 255\n2 b 300 0 0 255\n",
      r"t\.ctbl, line 3: R value '300' is not in 0\.\.255"),
    ("slicer", "t.ctbl", "0 bg 0 0 0 0\n1 left ventricle 10 20 30 255\n", r"line 2: expected 6 fields 'id name R G B A'.*got 7"),
    ("slicer", "t.ctbl", "# c\nx bg 0 0 0 0\n", r"line 2: id value 'x' is not an integer"),
    ("itksnap", "t.txt", '# ITK-SnAP Label Description File\n 1 255 0 0 1.5 1 1 "a"\n',
      r"line 2: -A- value '1.5' is not in 0\.\.1"),
    ("itksnap", "t.txt", '# ITK-SnAP Label Description File\n 1 255 0 0 1 1 1 "open\n',
      r"line 2: the label '\"open' has no closing"),
    ("itksnap", "t.txt", '# ITK-SnAP Label Description File\n 1 255 0 0 1 1 "a"\n',
      r"line 2: expected 7 fields before the label"),
    ("itksnap", "t.txt", '# ITK-SnAP Label Description File\n 1 255 0 0 1 2 1 "a"\n', r"line 2: VIS value '2' is not in 0\.\.1"),
    ("freesurfer", "tLUT.txt", "0 Unknown 0 0 0 0\n5 a 1 2 3\n", r"tLUT\.txt, line 2: expected 6 fields 'id name R G B T'"),
    ("freesurfer", "tLUT.txt", "0 Unknown 0 0 0 0\n\n5 a 1 2 3 x\n", r"line 3: T \(transparency\) value 'x' is not an integer"),
    ("colorfile", "t.csv", "0,bg,0,0,0\n1,a,1,2\n", r"t\.csv, line 2: expected 5 fields"),
    ("colorfile", "t.csv", "0,bg,0,0,0\n1,a,1,2,-3\n", r"line 2: B value '-3' is not an integer in 0\.\.255"),
]


@pytest.mark.parametrize("fmt,name,text,message", BAD, ids=[f"{b[0]}-{n}" for n, b in enumerate(BAD)])
def test_bad_lines_name_file_line_field_value(tmp_path, fmt, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ColorFileError, match=message) as info:
        LabelTable.from_file(path)
    assert info.value.path == str(path)
    assert str(path) in str(info.value)


DUPLICATES = {
    "slicer": "# Color table file\n0 bg 0 0 0 0\n5 a 1 2 3 255\n6 b 1 2 3 255\n5 c 1 2 3 255\n",
    "itksnap": '# ITK-SnAP Label Description File\n0 0 0 0 0 0 0 "bg"\n5 1 2 3 1 1 1 "a"\n6 1 2 3 1 1 1 "b"\n'
               '5 1 2 3 1 1 1 "c"\n',
    "freesurfer": "#$Id: FreeSurferColorLUT.txt\n0 bg 0 0 0 0\n5 a 1 2 3 0\n6 b 1 2 3 0\n5 c 1 2 3 0\n",
    "colorfile": "# colours\n0,bg,0,0,0\n5,a,1,2,3\n6,b,1,2,3\n5,c,1,2,3\n",
}


@pytest.mark.parametrize("fmt", FORMATS)
def test_duplicate_ids_name_both_lines(tmp_path, fmt):
    path = tmp_path / "dups.txt"
    path.write_text(DUPLICATES[fmt])
    assert detect_format(path) == fmt
    with pytest.raises(ColorFileError, match=r"dups\.txt, line 5: duplicate (id|index) 5 \(already defined on line 3\)"):
        LabelTable.from_file(path)


def test_detection_failure_and_unknown_format(tmp_path):
    path = tmp_path / "odd.txt"
    path.write_text("1 a b c d e f g h\n")
    with pytest.raises(ColorFileError, match=r"odd\.txt, line 1: cannot tell the colour-table format.*format="):
        LabelTable.from_file(path)
    with pytest.raises(VoxrayError, match="unknown colour-table format 'paraview'; choose one of colorfile, slicer, "
                                          "itksnap, freesurfer"):
        LabelTable.from_file(path, format="paraview")
    empty = tmp_path / "empty.ctbl"
    empty.write_text("# only a comment\n\n")
    with pytest.raises(ColorFileError, match=r"empty\.ctbl: no label entries"):
        LabelTable.from_file(empty)
    with pytest.raises(FileNotFoundError):
        LabelTable.from_file(tmp_path / "missing.ctbl")


# --------------------------------------------------------------------------
# writing: no partial files
# --------------------------------------------------------------------------


def leftovers(folder: Path) -> List[str]:
    return sorted(p.name for p in folder.iterdir())


def test_write_needs_a_format_and_leaves_nothing(tmp_path, frog_table):
    with pytest.raises(VoxrayError, match=r"labels\.txt: cannot tell the colour-table format from the file name"):
        frog_table.to_file(tmp_path / "labels.txt")
    assert leftovers(tmp_path) == []


def test_unwritable_name_leaves_the_old_file(tmp_path, frog_table):
    path = tmp_path / "labels.txt"
    path.write_text("old content\n")
    bad = frog_table.copy()
    bad.names[4] = 'eye "retina"'
    with pytest.raises(VoxrayError, match=r"label 4: name 'eye \"retina\"' holds a double quote"):
        bad.to_file(path, format="itksnap")
    assert path.read_text() == "old content\n"
    assert leftovers(tmp_path) == ["labels.txt"]


def test_failure_while_writing_removes_the_temporary_file(tmp_path, frog_table, monkeypatch):
    path = tmp_path / "frog.ctbl"

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space left"):
        frog_table.to_file(path)
    assert leftovers(tmp_path) == []
    monkeypatch.undo()
    frog_table.to_file(path)
    assert leftovers(tmp_path) == ["frog.ctbl"]


def test_write_into_a_missing_folder(tmp_path, frog_table):
    with pytest.raises(FileNotFoundError, match="folder to write into"):
        frog_table.to_file(tmp_path / "no" / "such" / "frog.ctbl")
    assert leftovers(tmp_path) == []


def test_write_colortable_checks_entries(tmp_path):
    with pytest.raises(VoxrayError, match="label 3 is listed twice"):
        write_colortable(tmp_path / "t.ctbl", [ColorTableEntry(3, "a", (0, 0, 0)), ColorTableEntry(3, "b", (0, 0, 0))])
    with pytest.raises(VoxrayError, match="no labels to write"):
        write_colortable(tmp_path / "t.ctbl", [])
    with pytest.raises(VoxrayError, match="starts with '#'"):
        write_colortable(tmp_path / "t.ctbl", [ColorTableEntry(1, "#1", (0, 0, 0))])
    assert leftovers(tmp_path) == []


def test_cli_labels_reads_every_format(shared_data, tmp_path, frog_table):
    from typer.testing import CliRunner

    from voxray.cli import app

    ctbl = tmp_path / "frog.ctbl"
    frog_table.to_file(ctbl)
    result = CliRunner().invoke(app, ["info", str(shared_data / FROG), "--labels", str(ctbl)])
    assert result.exit_code == 0, result.output
    assert re.search(r"^\s+10\s+\d+\s+liver$", result.output, re.M)
