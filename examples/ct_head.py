"""A continuous CT volume: a head CT angiogram rendered with a bone/vessel transfer function and
as a maximum intensity projection.

The NIfTI file is RAS-oriented; SimpleITK reads it into LPS with direction diag(-1, -1, 1), and
voxray places it in the world with that direction (no reorientation needed).

Run: python examples/ct_head.py   (writes examples/out/ct_composite.png and ct_mip.png)
"""

from pathlib import Path

import voxray

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
OUT = HERE / "out"


def main() -> None:
    OUT.mkdir(exist_ok=True)
    ct = voxray.read(DATA / "CT_AVM.nii.gz")  # values 0..563 (stored uint8, scl_slope 2.2)
    # Soft tissue faint and reddish, contrast-filled vessels and bone bright.
    color = voxray.ColorTF([(0, 0, 0, 0), (150, 0.55, 0.25, 0.15), (260, 0.9, 0.3, 0.25), (400, 1.0, 0.95, 0.85),
                            (563, 1, 1, 1)])
    opacity = voxray.OpacityTF([(0, 0.0), (140, 0.0), (200, 0.01), (300, 0.2), (420, 0.8), (563, 0.9)])
    view = dict(size=(512, 512), elevation=-90, azimuth=0, roll=180, zoom=1.2)
    voxray.render(ct, color=color, opacity=opacity, shade=True, **view).save(OUT / "ct_composite.png")
    voxray.render(ct, cmap="gray", range=(0, 563), blend="mip", **view).save(OUT / "ct_mip.png")
    print(f"wrote {OUT / 'ct_composite.png'} and {OUT / 'ct_mip.png'}")


if __name__ == "__main__":
    main()
