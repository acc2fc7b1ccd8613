"""What a new transfer function costs on its first frame.

The CPU engine classifies a volume's blocks (and builds its drawn-group bits, see
bench/HISTORY.md, "Session 7") on the first render with each table, and reuses both while
the table draws the same values. This renders tiny 8x8 frames of the bench volumes, so that
the rays cost next to nothing: five tables whose first visible value moves (each one new),
each rendered twice, and prints the median of both.

Usage (repository root, after ``make install``)::

    .venv/bin/python bench/new_table.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run as B  # noqa: E402

import voxray  # noqa: E402


def main() -> None:
    for key in ("ct", "synth", "mni"):
        scene = B.SCENES[f"{key}-composite"]
        arr, spacing, origin = B.load_data(scene["data"])
        _, xk = B.scene_tf(scene)
        vol = voxray.Volume(arr, spacing=spacing, origin=origin)
        cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=30, elevation=20)
        kw = dict(camera=cam, sample_distance=min(spacing), blend="composite", interpolation="linear",
                  threads=1, backend="cpu", size=(8, 8))
        voxray.render(vol, **kw, **xk)  # the min/max grid is built once per volume
        lo, hi = float(arr.min()), float(arr.max())
        new, same = [], []
        for i in range(5):
            x0 = lo + (hi - lo) * (0.30 + 0.01 * i)
            opacity = voxray.OpacityTF([(x0, 0.0), (x0 + (hi - lo) * 0.1, 0.3), (hi, 0.5)])
            for times in (new, same):
                t = time.perf_counter()
                voxray.render(vol, color=xk["color"], opacity=opacity, **kw)
                times.append(time.perf_counter() - t)
        print(f"{scene['title']}: 8x8 frame with a new table {np.median(new) * 1e3:.1f} ms, "
              f"the same table again {np.median(same) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
