"""Multi-volume cost: ms/frame for 1, 2, 4 and 8 volumes, disjoint and overlapping.

Usage (from the repository root)::

    .venv/bin/python bench/multivolume.py              # 128^3 volumes, 512x512, 5 frames each
    .venv/bin/python bench/multivolume.py --n 96 --size 256 --frames 3

Every layer is the same 128^3 float32 field of smooth blobs (one numpy array shared by all layers:
the voxels are never copied) with its own colour map. "disjoint" places the layers side by side
along x, 1.25 volume widths apart; "overlapping" places them on top of each other, each shifted by
a tenth of a width and rotated a little, so every ray meets all of them. The camera frames the union
and orbits by 36 degrees a frame. The claim to check: the cost grows with the number of volumes
only where they overlap along a ray, i.e. disjoint scenes cost about what their volumes cost alone.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import voxray
from voxray.render import scene_bounds

CMAPS = ["viridis", "magma", "cividis", "plasma", "inferno", "gray", "cool", "hot"]


def field(n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32) / (n - 1)
    out = np.zeros((n, n, n), np.float32)
    for _ in range(12):
        c = rng.uniform(0.2, 0.8, 3)
        s = rng.uniform(0.05, 0.15)
        out += np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) / (2 * s * s)).astype(np.float32)
    return out


def rotation_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    m = np.eye(4)
    m[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return m


def layers(volume: voxray.Volume, count: int, arrangement: str, n: int) -> list:
    out = []
    hi = float(volume.range[1])
    for i in range(count):
        t = np.eye(4)
        if arrangement == "disjoint":
            t[0, 3] = 1.25 * n * i
        else:
            centre = np.array([(n - 1) / 2] * 3)
            t = rotation_z(7.0 * i)
            t[:3, 3] = centre - t[:3, :3] @ centre + (0.1 * n * i, 0.05 * n * i, 0)
        out.append(voxray.Layer(volume, cmap=CMAPS[i % len(CMAPS)], range=(0.2 * hi, hi),
                                opacity=voxray.OpacityTF.ramp(0.2 * hi, hi, hi_opacity=0.3), transform=t))
    return out


def time_scene(scene_layers: list, size: int, frames: int) -> tuple:
    """(ms per frame of the scene, ms per frame of its layers each rendered alone, summed)."""
    camera = voxray.Camera.looking_at(scene_bounds(scene_layers), azimuth=30, elevation=20)
    voxray.render(scene_layers, camera=camera, size=(8, 8))  # builds the skip grid once per volume
    scene, alone = [], []
    for _ in range(frames):
        start = time.perf_counter()
        voxray.render(scene_layers, camera=camera, size=(size, size))
        scene.append((time.perf_counter() - start) * 1000)
        total = 0.0
        for layer in scene_layers:
            start = time.perf_counter()
            voxray.render([layer], camera=camera, size=(size, size))
            total += (time.perf_counter() - start) * 1000
        alone.append(total)
        camera.azimuth(36)
    return scene, alone


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=128, help="volume side (voxels)")
    parser.add_argument("--size", type=int, default=512, help="image side (pixels)")
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()
    volume = voxray.Volume(field(args.n))
    print(f"{args.n}^3 float32 layers sharing one array, {args.size}x{args.size}, median of {args.frames} frames (min-max)")
    print("'alone' is the sum of the layers rendered one by one with the same camera; 'ratio' = scene / alone")
    print(f"{'volumes':>8} | {'disjoint ms':>16} {'alone':>7} {'ratio':>6} | {'overlapping ms':>16} {'alone':>7} {'ratio':>6}")
    for count in (1, 2, 4, 8):
        row = []
        for arrangement in ("disjoint", "overlapping"):
            t, alone = time_scene(layers(volume, count, arrangement, args.n), args.size, args.frames)
            med, med_alone = statistics.median(t), statistics.median(alone)
            row.append(f"{med:7.1f} ({min(t):3.0f}-{max(t):3.0f}) {med_alone:7.1f} {med / med_alone:6.2f}")
        print(f"{count:>8} | {row[0]} | {row[1]}")


if __name__ == "__main__":
    main()
