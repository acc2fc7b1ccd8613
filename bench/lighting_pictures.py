"""The frog label field and the CT_AVM angiogram in each lighting mode, tiled into one picture:
docs/images/lighting.png (README and docs/lighting.md).

Usage (from the repository root)::

    .venv/bin/python bench/lighting_pictures.py                     # 256x256 tiles, halved
    .venv/bin/python bench/lighting_pictures.py --size 512 --scale 1 --out /tmp/lighting.png

Rows: the frog (colour file, opacity 0.5, smooth labels; bench/lighting.py's scene) and the CT
with bench/run.py's ``CT_TF`` (transparent below 70, as bench/pathtrace.py and
docs/images/path-ct.png): the ``ct-bone`` preset of bench/lighting.py gives the angiogram's
background (values near 0) an opacity of about 0.02, a faint medium that gradient shading leaves
dark but that scattering lights up as a fog filling the box (in ``"path"`` and in VTK's volumetric
scattering alike). Each from azimuth 30, elevation 20. Columns, left to right:
``"headlight"``; ``"shadows"`` and ``"ao"`` with their defaults (shadows: bench/lighting.py's key
light from the camera's upper left); ``"path"`` with that key light at intensity 2.5 and a
uniform environment of 0.35, ``gradient_blend=0.6``, ``--spp`` samples per pixel. CPU engine.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from PIL import Image as PILImage

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lighting as bench_lighting  # noqa: E402  (bench/lighting.py: the scenes and the key light)
import run  # noqa: E402  (bench/run.py: CT_TF)

import voxray  # noqa: E402
from voxray.lighting import AmbientOcclusion, PathTracing, Shadows  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODES = ("headlight", "shadows", "ao", "path")


def tiles(size: int, spp: int) -> list:
    """Rows of uint8 RGB tiles over black: one row per scene, one tile per mode."""
    rows = []
    for name, vol, tf in bench_lighting.scenes():
        if name == "ct":
            tf = dict(color=run.CT_TF["color_points"], opacity=run.CT_TF["opacity_points"])
        cam = voxray.Camera.looking_at(vol.bounds, azimuth=30, elevation=20)
        key = bench_lighting.key_light(cam)
        kw = dict(camera=cam, size=(size, size), backend="cpu", **{"shade": True, **tf})
        sun = voxray.Light.directional(key.direction, intensity=2.5)
        sky = voxray.Light.environment(np.full((8, 16, 3), 0.35, np.float32))
        row = []
        for mode in MODES:
            if mode == "headlight":
                img = voxray.render(vol, **kw)
            elif mode == "shadows":
                img = voxray.render(vol, lighting=Shadows(), lights=[key], **kw)
            elif mode == "ao":
                img = voxray.render(vol, lighting=AmbientOcclusion(), **kw)
            else:
                img = voxray.render(vol, lighting=PathTracing(spp=spp, gradient_blend=0.6), lights=[sun, sky], **kw)
            print(f"{name} {mode}", flush=True)
            row.append(np.asarray(img)[..., :3])
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=256, help="tile side in pixels, before --scale")
    parser.add_argument("--spp", type=int, default=64, help="samples per pixel of the path-traced tiles")
    parser.add_argument("--scale", type=float, default=0.5, help="the tiled picture is resized by this")
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "images", "lighting.png"))
    args = parser.parse_args()
    picture = np.concatenate([np.concatenate(row, axis=1) for row in tiles(args.size, args.spp)], axis=0)
    out = PILImage.fromarray(picture)
    if args.scale != 1:
        out = out.resize((round(out.width * args.scale), round(out.height * args.scale)), PILImage.LANCZOS)
    out.save(args.out)
    print(f"wrote {args.out} ({out.width}x{out.height})")


if __name__ == "__main__":
    main()
