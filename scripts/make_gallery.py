#!/usr/bin/env python3
"""Writes docs/gallery.md and its pictures (docs/images/gallery/): every preset, every blend mode.

Run from the repository root after a change to the presets or the renderer:
    python scripts/make_gallery.py
tests/test_docs.py checks that the page shows every preset and blend mode and that its pictures exist.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

import voxray  # noqa: E402

OUT = ROOT / "docs" / "images" / "gallery"
SIZE = (192, 192)
CT = ROOT / "examples" / "data" / "CT_AVM.nii.gz"
MR = ROOT / "examples" / "data" / "T1.nii.gz"
# The view of these two files the other docs use.
VIEW = {"elevation": -90.0, "roll": 180.0}
ISO = 250.0  # CT_AVM's values: vessels and bone above it


def _cell(path: Path, caption: str) -> str:
    return f"![{caption}](images/gallery/{path.name})<br>{caption}"


def _table(cells: list, columns: int) -> list:
    rows = ["| " + " | ".join([""] * columns) + " |", "|" + "---|" * columns]
    for start in range(0, len(cells), columns):
        row = cells[start:start + columns]
        rows.append("| " + " | ".join(row + [""] * (columns - len(row))) + " |")
    return rows


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    ct, mr = voxray.read(CT), voxray.read(MR)
    preset_cells = []
    for p in voxray.PRESETS.values():
        volume = ct if p.units == "HU" else mr
        kwargs = p.render_kwargs(range=None if p.units == "HU" else mr.range)
        path = OUT / f"preset-{p.name}.png"
        voxray.render(volume, size=SIZE, **VIEW, **kwargs).save(path)
        preset_cells.append(_cell(path, f"`{p.name}`"))
    blend_cells = []
    for mode in voxray.BLEND_MODES:
        kwargs = {"iso": [ISO], "shade": True} if mode == "iso" else {}
        path = OUT / f"blend-{mode}.png"
        voxray.render(ct, cmap="bone", blend=mode, size=SIZE, **VIEW, **kwargs).save(path)
        blend_cells.append(_cell(path, f'`blend="{mode}"`'))
    lines = [
        "# Gallery",
        "",
        "Written by `python scripts/make_gallery.py` (do not edit by hand).",
        "",
        "## Presets",
        "",
        "`voxray.render(volume, **voxray.preset(name).render_kwargs(), elevation=-90, roll=180)`. The CT presets",
        "(Hounsfield units) on `examples/data/CT_AVM.nii.gz`, whose values (0 to 563) are not Hounsfield",
        "units, so the presets draw what their HU thresholds select there; the MR presets (arbitrary units)",
        "on `examples/data/T1.nii.gz`, scaled to its range (`render_kwargs(range=mr.range)`).",
        "",
        *_table(preset_cells, 4),
        "",
        "## Blend modes",
        "",
        "`voxray.render(ct, cmap=\"bone\", blend=mode)` on the same CT (its default opacity ramp over the",
        f"data range); `iso` draws the surface at {ISO:g}, shaded; `minip`, the darkest value along each",
        "ray, is the air around the head.",
        "",
        *_table(blend_cells, 3),
        "",
    ]
    (ROOT / "docs" / "gallery.md").write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote docs/gallery.md and {len(preset_cells) + len(blend_cells)} pictures in {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
