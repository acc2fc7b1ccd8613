"""Renders every data set of tests/data with no options and writes them side by side:
docs/images/no-options-montage.png (docs/defaults.md shows it).

    .venv/bin/python scripts/montage.py [--data tests/data] [--size 256] [-o docs/images/no-options-montage.png]

Each tile is ``voxray.render(voxray.read(path), size=(size, size))``, the same as
``voxray render PATH -o tile.png --size SxS``: the automatic transfer function, and 3D Slicer's
anterior view for the files that say how the patient lies (NIfTI here).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parent.parent
VOLUME_SUFFIXES = (".nii.gz", ".nii", ".mha", ".mhd", ".nrrd", ".nhdr", ".vtk")


def volumes(data: Path) -> list:
    """One volume file per data set folder, in name order."""
    found = []
    for folder in sorted(p for p in data.iterdir() if p.is_dir()):
        files = sorted(f for f in folder.iterdir() if f.name.endswith(VOLUME_SUFFIXES))
        if files:
            found.append(files[0])
    return found


def main() -> None:
    import voxray

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get("VOXRAY_DATA") or ROOT / "tests" / "data"))
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--columns", type=int, default=4)
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "docs" / "images" / "no-options-montage.png")
    args = ap.parse_args()
    files = volumes(args.data)
    s, cols = args.size, args.columns
    rows = -(-len(files) // cols)
    caption = 18
    sheet = Image.new("RGB", (cols * s, rows * (s + caption)), (0, 0, 0))
    draw = ImageDraw.Draw(sheet)
    for n, path in enumerate(files):
        vol = voxray.read(path)
        tile = np.asarray(voxray.render(vol, size=(s, s)))[..., :3]
        x, y = (n % cols) * s, (n // cols) * (s + caption)
        sheet.paste(Image.fromarray(tile), (x, y + caption))
        view = "anterior view" if vol.anatomical else "VTK view"
        draw.text((x + 4, y + 3), f"{path.parent.name} ({view})", fill=(230, 230, 230))
        print(f"{path.relative_to(args.data)}: {view}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.output, optimize=True)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
