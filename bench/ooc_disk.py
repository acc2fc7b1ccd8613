"""A real on-disk pyramid: a procedural uint16 volume written by ``voxray convert`` as OME-Zarr, then
rendered out of core (``voxray render``'s path) against loading the finest level whole and
against napari's 3D view of the same store (which draws the coarsest level only).

Usage (from the repository root; each step runs in its own process, so that its peak RSS is
its own; the store is large: keep it out of the repository)::

    .venv/bin/python bench/ooc_disk.py --side 1024 --store /work/ooc-data/p1024.ome.zarr
    .venv/bin/python bench/ooc_disk.py --side 1024 --store ... --steps render whole napari

``napari`` needs a display: run under ``xvfb-run -a``. Images go beside the store
(``<store>.voxray.png``, ``<store>.whole.png``, ``<store>.napari.png``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

VIEW = dict(azimuth=30, elevation=25)
# Maximum intensity, as napari draws it (its "translucent" mode came out black under Xvfb): the
# phantom's values reach 230 x 250.
DRAW = dict(cmap="gray", range=(0, 57500), blend="mip")


def source(side: int):
    """The phantom of bench/ooc.py at ``side``^3 as uint16 (values x 250), a lazy Dask array."""
    from ooc import level_array

    return level_array(side, 0).astype(np.uint16) * np.uint16(250)


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def step_write(side: int, store: str, memory_limit: str) -> dict:
    import voxray
    from voxray.convert import convert

    t = time.perf_counter()
    convert(voxray.open(source(side)), store, chunks=128)
    return dict(seconds=time.perf_counter() - t, peak_rss_mib=peak_mib(), levels=len(voxray.open(store).levels))


def step_render(side: int, store: str, memory_limit: str, image: int = 1024) -> dict:
    import voxray

    t = time.perf_counter()
    ms = voxray.open(store, memory_limit=memory_limit)
    img = voxray.render(ms, size=(image, image), **DRAW, **VIEW)
    seconds = time.perf_counter() - t
    img.save(store + ".voxray.png")
    return dict(seconds=seconds, peak_rss_mib=peak_mib(), **ms.last_frame)


def step_whole(side: int, store: str, memory_limit: str, image: int = 1024) -> dict:
    import voxray
    from voxray.errors import VoxrayError

    ms = voxray.open(store, memory_limit=memory_limit)
    try:
        ms.volume(0)
        refused = ""
    except VoxrayError as exc:
        refused = str(exc)
    if ms.levels[0].nbytes > 4 * 2**30:  # not on a shared 23 GiB machine
        return dict(refused=refused, read_s=None, seconds=None, peak_rss_mib=peak_mib())
    # What it costs without the budget: the finest level read whole, then the same frame.
    t = time.perf_counter()
    vol = voxray.open(store, memory_limit="64GiB").volume(0)
    read = time.perf_counter() - t
    img = voxray.render(vol, size=(image, image), **DRAW, **VIEW)
    seconds = time.perf_counter() - t
    img.save(store + ".whole.png")
    return dict(refused=refused, read_s=read, seconds=seconds, peak_rss_mib=peak_mib())


def step_napari(side: int, store: str, memory_limit: str, image: int = 1024) -> dict:
    """napari as napari-ome-zarr opens a store (ome-zarr's reader: one Dask array per level,
    ``multiscale=True``), in 3D: napari then draws the coarsest level."""
    import napari
    from ome_zarr.io import parse_url
    from ome_zarr.reader import Reader
    from PIL import Image

    t = time.perf_counter()
    node = next(iter(Reader(parse_url(store))()))
    viewer = napari.Viewer(show=True)  # a hidden window's screenshot is blank under Xvfb
    layer = viewer.add_image(node.data, multiscale=True, colormap="gray", contrast_limits=DRAW["range"],
                             rendering="mip")
    viewer.dims.ndisplay = 3
    viewer.reset_view()
    viewer.camera.angles = (0, VIEW["elevation"], VIEW["azimuth"])
    shot = viewer.screenshot(canvas_only=True, size=(image, image), flash=False)
    seconds = time.perf_counter() - t
    Image.fromarray(np.asarray(shot)).save(store + ".napari.png")
    level = int(layer.data_level)
    viewer.close()
    return dict(seconds=seconds, peak_rss_mib=peak_mib(), level=level, level_shape=list(node.data[level].shape))


STEPS = {"write": step_write, "render": step_render, "whole": step_whole, "napari": step_napari}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--side", type=int, default=1024)
    parser.add_argument("--store", required=True)
    parser.add_argument("--memory-limit", default="1GiB")
    parser.add_argument("--steps", nargs="*", default=list(STEPS))
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(STEPS[args.one](args.side, args.store, args.memory_limit)))
        return
    for name in args.steps:
        cmd = [sys.executable, __file__, "--one", name, "--side", str(args.side), "--store", args.store,
               "--memory-limit", args.memory_limit]
        out = subprocess.run(cmd, capture_output=True, text=True)
        lines = out.stdout.strip().splitlines()
        result = lines[-1] if out.returncode == 0 and lines else f"failed ({out.returncode}): {out.stderr[-2000:]}"
        print(f"{name}: {result}", flush=True)


if __name__ == "__main__":
    main()
