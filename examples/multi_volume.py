"""Multi-volume scenes: volumes with their own grids, transfer functions and transforms, mixed
sample by sample along each ray.

1. ``scenes/mri_moved_copy.json`` -- the two-volume demo of Krissian & Falcon-Torres (2012): an
   MRI and a rotated, shifted copy of itself, each with its own colour map. Where the two
   overlap, their media mix (extinctions add), whatever their order.
2. ``scenes/ct_labels.json`` -- a CT angiogram with a label field (on its own, coarser grid)
   drawn over it; the CT is masked out where the vessel label is.
3. The same MRI pair built in Python, with the "over" rule for comparison.

Run: python examples/multi_volume.py   (writes PNGs under examples/out/)
"""

from pathlib import Path

import numpy as np

import voxray

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for name in ("mri_moved_copy", "ct_labels"):
        scene = voxray.Scene.load(HERE / "scenes" / f"{name}.json")
        scene.render().save(OUT / f"{name}.png")
        print(f"wrote {OUT / f'{name}.png'} ({len(scene.layers)} volumes)")

    # The Python API: the same file read once, drawn twice (the voxels are shared, not copied).
    mri = voxray.read(HERE / "data" / "T1.nii.gz")
    b = np.array(mri.bounds)
    centre = np.array([(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2])
    angle = np.radians(30)
    moved = np.eye(4)
    moved[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    moved[:3, 3] = centre - moved[:3, :3] @ centre + (75, 0, 20)
    layers = [
        voxray.Layer(mri, cmap="gray", range=(20, 200), opacity=voxray.OpacityTF.ramp(20, 200, hi_opacity=0.12), shade=True),
        voxray.Layer(mri, cmap="inferno", range=(20, 200), opacity=voxray.OpacityTF.ramp(20, 200, hi_opacity=0.12),
                     shade=True, transform=moved),
    ]
    img = voxray.render(layers, overlap="over", azimuth=20, elevation=-65, zoom=1.4, size=(512, 384))
    img.save(OUT / "mri_moved_copy_over.png")
    print(f"wrote {OUT / 'mri_moved_copy_over.png'}")


if __name__ == "__main__":
    main()
