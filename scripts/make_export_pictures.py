#!/usr/bin/env python3
"""Writes docs/images/export-mesh.png and export-points.png: what voxray's exports look like in a 3D viewer.

Exports the frog's organs and skeleton as meshes (voxray.export_mesh, PLY with the label colours)
and the CT angiogram's vessels as a point cloud (voxray.export_points, PLY coloured by value), reads
the files back with pyvista and renders them offscreen (VTK's EGL window: no display needed, as
tests/vtk_reference.py). Needs `pip install 'voxray[export]' pyvista`:
    python scripts/make_export_pictures.py
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))
if not os.environ.get("DISPLAY"):  # the object factory would try X11 first and warn before falling back to EGL
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402
from PIL import Image  # noqa: E402

import voxray  # noqa: E402

DATA = ROOT / "examples" / "data"
IMAGES = ROOT / "docs" / "images"
SIZE = (640, 480)  # the README frog's size
BACKGROUND = (0.08, 0.08, 0.12)  # the README's frog renders
SKELETON = 13  # in examples/data/colorfile.txt


def _plotter() -> pv.Plotter:
    plotter = pv.Plotter(off_screen=True, window_size=list(SIZE))
    plotter.set_background(BACKGROUND)
    return plotter


def _colours(mesh: pv.PolyData) -> pv.PolyData:
    """The file's colours as an RGB array: with the PLY's RGBA (alpha 255) pyvista ignores `opacity`."""
    key = "RGBA" if "RGBA" in mesh.point_data else "RGB"
    mesh.point_data["colour"] = np.ascontiguousarray(mesh.point_data[key][:, :3])
    return mesh


def _view(plotter: pv.Plotter, *, azimuth: float = 0.0, elevation: float = 0.0, roll: float = 0.0,
          zoom: float = 1.0) -> None:
    """voxray's camera (VTK's reset camera looking down -z, then azimuth, elevation, roll)."""
    plotter.view_xy()
    cam = plotter.renderer.GetActiveCamera()
    cam.Azimuth(azimuth)
    cam.Elevation(elevation)
    cam.OrthogonalizeViewUp()
    cam.Roll(roll)
    plotter.renderer.ResetCameraClippingRange()
    cam.Zoom(zoom)


def _save(plotter: pv.Plotter, name: str) -> Path:
    out = IMAGES / name
    Image.fromarray(plotter.screenshot(None, return_img=True)).save(out, optimize=True)
    plotter.close()
    print(f"wrote {out.relative_to(ROOT)} ({out.stat().st_size // 1024} kB)")
    return out


def mesh_picture(folder: Path) -> None:
    frog = voxray.read(DATA / "frogtissue.mhd")
    table = voxray.LabelTable.from_colorfile(DATA / "colorfile.txt")
    organs = [int(i) for i in np.unique(frog.array) if i not in (0, SKELETON)]
    parts = {"organs": organs, "skeleton": [SKELETON]}
    plotter = _plotter()
    for name, labels in parts.items():
        path = folder / f"{name}.ply"
        rep = voxray.export_mesh(frog, path, labels=labels, label_table=table, smooth=20, decimate=0.5)
        print(f"  {path.name}: {len(rep.parts)} labels, {rep.faces} faces")
        # Translucent skeleton without depth peeling: llvmpipe's EGL context drops peeled layers.
        plotter.add_mesh(_colours(pv.read(path)), scalars="colour", rgb=True, smooth_shading=True,
                         opacity=0.3 if name == "skeleton" else 1.0, specular=0.3)
    _view(plotter, azimuth=30, elevation=20, zoom=1.5)  # examples/frog_labels.py's view
    _save(plotter, "export-mesh.png")


def points_picture(folder: Path) -> None:
    ct = voxray.read(DATA / "CT_AVM.nii.gz")
    path = folder / "vessels.ply"
    lo, hi = 250.0, float(ct.range[1])  # CT_AVM's vessels and bone (its values are not HU)
    n = voxray.export_points(ct, path, range=(lo, hi), cmap="inferno", subsample=0.25, jitter="random", seed=1)
    print(f"  {path.name}: {n} points")
    plotter = _plotter()
    plotter.add_points(_colours(pv.read(path)), scalars="colour", rgb=True, point_size=2.5,
                       render_points_as_spheres=True)
    _view(plotter, elevation=-90, roll=180, zoom=1.6)  # the view of CT_AVM the other docs use
    _save(plotter, "export-points.png")


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        mesh_picture(Path(tmp))
        points_picture(Path(tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
