"""The classic VTK label-field tutorial, in voxray.

The VTK version reads a segmented .mha, casts it to unsigned short, builds a colour transfer
function from a label colour file, gives every label opacity 0.25 and the background 0, adds a
gradient-opacity function, turns on shading and linear interpolation, ray-casts with
"classify first" compositing, clips with a plane through the centre and grabs a PNG. Here it is
the same scene in a few lines, on the CPU, with no cast and no OpenGL.

Run: python examples/frog_labels.py   (writes examples/out/frog.png and frog_clipped.png)
"""

from pathlib import Path

import voxray

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
OUT = HERE / "out"


def main() -> None:
    OUT.mkdir(exist_ok=True)
    vol = voxray.read(DATA / "frogtissue.mhd")  # uint8 labels, kept as they are
    labels = voxray.LabelTable.from_colorfile(DATA / "colorfile.txt", opacity=0.25)  # label 0 transparent
    # The tutorial's gradient opacity: flat regions fade, boundaries stay.
    gradient_opacity = voxray.OpacityTF([(1, 0.0), (5, 0.1), (100, 1.0)])
    common = dict(labels=labels, gradient_opacity=gradient_opacity, shade=True, ambient=0.4, diffuse=0.6,
                  specular=0.2, interpolation="linear",
                  classify_first=True, size=(640, 480), azimuth=30, elevation=20, zoom=1.5,
                  background=(0.08, 0.08, 0.12))

    voxray.render(vol, **common).save(OUT / "frog.png")
    # Clip at the centre, keeping the half the normal (0, 0, -1) points into (VTK's convention).
    voxray.render(vol, clip_planes=[(vol.center, (0, 0, -1))], **common).save(OUT / "frog_clipped.png")
    print(f"wrote {OUT / 'frog.png'} and {OUT / 'frog_clipped.png'}")


if __name__ == "__main__":
    main()
