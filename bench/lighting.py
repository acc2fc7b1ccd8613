"""The cost of lighting="shadows" and "ao" relative to the headlight, on the frog label field and
the CT (one render each, after a warm-up render that builds the skip grids).

Usage (from the repository root)::

    .venv/bin/python bench/lighting.py                    # 512x512, both data sets
    .venv/bin/python bench/lighting.py --size 256 --out /tmp/lighting   # also writes the PNGs

The light is one white directional light from the upper left of the camera (elevation 45
degrees, azimuth -45 degrees from the view direction). Not measured here: VTK's
volumetric-shadow render of the same scene (see docs/lighting.md for the correspondence).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import voxray
from voxray.lighting import AmbientOcclusion, Shadows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scenes():
    frog = voxray.read(os.path.join(ROOT, "examples/data/frogtissue.mhd"))
    labels = voxray.LabelTable.from_colorfile(os.path.join(ROOT, "examples/data/colorfile.txt"), opacity=0.5)
    yield "frog", frog, dict(labels=labels, interpolation="smooth")
    ct = voxray.read(os.path.join(ROOT, "examples/data/CT_AVM.nii.gz"))
    yield "ct", ct, voxray.preset("ct-bone").render_kwargs()


def key_light(cam: voxray.Camera) -> voxray.Light:
    """A light from the camera's upper left: the view direction turned by 45 degrees up and left."""
    forward = np.subtract(cam.focal_point, cam.position)
    forward = forward / np.linalg.norm(forward)
    up = np.asarray(cam.view_up, float)
    up = up - forward * np.dot(up, forward)
    up = up / np.linalg.norm(up)
    right = np.cross(forward, up)
    return voxray.Light.directional(tuple(forward - 0.7 * up + 0.7 * right))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--out", default=None, help="folder for the PNGs")
    args = parser.parse_args()
    size = (args.size, args.size)
    print(f"{args.size}x{args.size}, CPU, one render after a warm-up; cost relative to the headlight")
    print(f"{'scene':6} {'lighting':10} {'s':>8} {'x headlight':>11}")
    for name, vol, tf in scenes():
        cam = voxray.Camera.looking_at(vol.bounds, azimuth=30, elevation=20)
        kw = dict(camera=cam, size=size, backend="cpu", **{"shade": True, **tf})
        modes = [("headlight", "headlight", None), ("shadows", Shadows(), [key_light(cam)]),
                 ("ao", AmbientOcclusion(), None)]
        voxray.render(vol, **kw)
        base = None
        for label, lighting, lights in modes:
            start = time.perf_counter()
            img = voxray.render(vol, lighting=lighting, lights=lights, **kw)
            seconds = time.perf_counter() - start
            base = base or seconds
            print(f"{name:6} {label:10} {seconds:8.2f} {seconds / base:11.1f}")
            if args.out:
                os.makedirs(args.out, exist_ok=True)
                img.save(os.path.join(args.out, f"{name}-{label}.png"))


if __name__ == "__main__":
    main()
