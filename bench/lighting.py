"""The cost of lighting="shadows" and "ao" relative to the headlight, on the frog label field and
the CT (one render each, after a warm-up render that builds the skip grids).

Usage (from the repository root)::

    .venv/bin/python bench/lighting.py                    # 512x512, both data sets
    .venv/bin/python bench/lighting.py --size 256 --out /tmp/lighting   # also writes the PNGs
    .venv/bin/python bench/lighting.py --size 256 --no-vtk              # without VTK's row
    .venv/bin/python bench/lighting.py --size 256 --no-vtk --gpu gpu-software   # and the GPU column

The light is one white directional light from the upper left of the camera (elevation 45
degrees, azimuth -45 degrees from the view direction).

``--gpu BACKEND`` (``gpu-software``: Mesa's lavapipe, ``gpu``: the best adapter) adds a column:
the same render on that GPU engine (after its own warm-up render, which compiles the pipeline
and uploads the volume), its cost relative to the GPU's headlight, and its largest difference
from the CPU's image (max over pixels and channels, in /255).

The ``vtk-shadows`` row is VTK's vtkGPUVolumeRayCastMapper (VTK >= 9.2; here headless through
EGL, Mesa's llvmpipe: a software OpenGL, so its time is not a GPU's) with volumetric shadows
(``SetVolumetricScatteringBlending(1)``, ``SetGlobalIlluminationReach(1)``, anisotropy 0) of the
same scene: the same volume placed by a user matrix (``direction_as_user_matrix``), the same
camera (given explicitly), the same light as a VTK scene light, the same transfer functions and
shading coefficients, sample distance the finest voxel spacing, no jittering. The frog's labels
are nearest-interpolated in VTK (it has no smooth label interpolation). Its time is the second
of two frames (the first compiles the shaders). ``--images DIR`` writes, per scene, the
side-by-side ``lighting-vtk-<scene>.png``: voxray's ``"shadows"`` (left) and VTK's (right).
The semantic mapping of the two models is in docs/lighting.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import voxray
from voxray.lighting import AmbientOcclusion, Shadows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))  # vtk_reference.py lives there


def scenes(names=("frog", "ct")):
    if "frog" in names:
        frog = voxray.read(os.path.join(ROOT, "examples/data/frogtissue.mhd"))
        labels = voxray.LabelTable.from_colorfile(os.path.join(ROOT, "examples/data/colorfile.txt"), opacity=0.5)
        yield "frog", frog, dict(labels=labels, interpolation="smooth")
    if "ct" in names:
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


def vtk_inputs(vol: voxray.Volume, tf: dict) -> dict:
    """vtk_render's arguments for the voxray scene ``(vol, tf)``: data, placement, classification,
    shading (the Layer's defaults where the scene sets none)."""
    layer = voxray.Layer(vol, **tf)
    kw = layer._kwargs
    out = dict(spacing=vol.spacing, origin=vol.origin, direction=np.asarray(vol.direction), direction_as_user_matrix=True,
               shade=True, ambient=kw["ambient"], diffuse=kw["diffuse"], specular=kw["specular"],
               specular_power=kw["specular_power"], opacity_unit_distance=kw["opacity_unit_distance"],
               sample_distance=float(min(vol.spacing)))
    table = tf.get("labels")
    if table is not None:
        out["labels"] = {lab: table.rgba(lab) for lab in table.labels() if table.rgba(lab)[3] > 0}
        out["interpolation"] = "nearest"
    else:
        out["color_points"] = [p[:4] for p in kw["color"]]
        out["opacity_points"] = [p[:2] for p in kw["opacity"]]
    return out


def vtk_shadows(vol: voxray.Volume, tf: dict, cam: voxray.Camera, light: voxray.Light, size) -> tuple:
    """VTK's volumetric-shadow render of the scene: (RGBA float image, seconds of the second frame)."""
    from vtk_reference import vtk_render

    camera = dict(position=tuple(cam.position), focal_point=tuple(cam.focal_point), view_up=tuple(cam.view_up),
                  view_angle=cam.view_angle)
    out = vtk_render(vol.array, camera=camera, size=size, frames=2, lights=[{"direction": light.direction}],
                     volumetric_scattering_blending=1.0, global_illumination_reach=1.0, **vtk_inputs(vol, tf))
    return out["image"], out["seconds"][-1]


def side_by_side(left: np.ndarray, right: np.ndarray, path: str) -> None:
    """Two premultiplied images (so their RGB is the picture over black) side by side with a
    4-pixel gap, as one PNG."""
    from PIL import Image as PILImage

    left, right = (np.clip(np.asarray(a, np.float32)[..., :3], 0, 1) for a in (left, right))
    gap = np.zeros((left.shape[0], 4, 3), np.float32)
    PILImage.fromarray(np.rint(np.concatenate([left, gap, right], axis=1) * 255).astype(np.uint8)).save(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--out", default=None, help="folder for the PNGs")
    parser.add_argument("--images", default=None, help="folder for the side-by-side voxray/VTK PNGs")
    parser.add_argument("--no-vtk", action="store_true", help="skip VTK's volumetric-shadow row")
    parser.add_argument("--gpu", default=None, help="also time this GPU backend (gpu-software, gpu)")
    parser.add_argument("--scenes", nargs="+", default=["frog", "ct"], choices=["frog", "ct"], help="which data sets")
    args = parser.parse_args()
    size = (args.size, args.size)
    print(f"{args.size}x{args.size}, CPU, one render after a warm-up; cost relative to the headlight")
    gpu_head = f" {'gpu s':>8} {'x headlight':>11} {'max diff/255':>12}" if args.gpu else ""
    print(f"{'scene':6} {'lighting':10} {'s':>8} {'x headlight':>11}{gpu_head}")
    for name, vol, tf in scenes(args.scenes):
        cam = voxray.Camera.looking_at(vol.bounds, azimuth=30, elevation=20)
        kw = dict(camera=cam, size=size, backend="cpu", **{"shade": True, **tf})
        modes = [("headlight", "headlight", None), ("shadows", Shadows(), [key_light(cam)]),
                 ("ao", AmbientOcclusion(), None)]
        voxray.render(vol, **kw)
        gpu_kw = dict(kw, backend=args.gpu)
        if args.gpu:
            voxray.render(vol, **gpu_kw)
        base = None
        gpu_base = None
        shadowed = None
        for label, lighting, lights in modes:
            start = time.perf_counter()
            img = voxray.render(vol, lighting=lighting, lights=lights, **kw)
            seconds = time.perf_counter() - start
            base = base or seconds
            gpu_cells = ""
            if args.gpu:
                start = time.perf_counter()
                try:
                    gpu_img = voxray.render(vol, lighting=lighting, lights=lights, **gpu_kw)
                except voxray.VoxrayError as e:
                    # What the GPU still refuses (docs/lighting.md, "Engines").
                    gpu_cells = f" refused: {e}"
                else:
                    gpu_seconds = time.perf_counter() - start
                    gpu_base = gpu_base or gpu_seconds
                    ours, cpu = (np.asarray(i.premultiplied, np.float64) for i in (gpu_img, img))
                    gpu_cells = f" {gpu_seconds:8.2f} {gpu_seconds / gpu_base:11.1f} {np.abs(ours - cpu).max() * 255:12.2f}"
            print(f"{name:6} {label:10} {seconds:8.2f} {seconds / base:11.1f}{gpu_cells}", flush=True)
            if label == "shadows":
                shadowed = img
            if args.out:
                os.makedirs(args.out, exist_ok=True)
                img.save(os.path.join(args.out, f"{name}-{label}.png"))
        if not args.no_vtk:
            image, seconds = vtk_shadows(vol, tf, cam, key_light(cam), size)
            print(f"{name:6} {'vtk-shadows':10} {seconds:8.2f} {seconds / base:11.1f}", flush=True)
            if args.images:
                os.makedirs(args.images, exist_ok=True)
                # Both over black: voxray's premultiplied RGB, VTK's read back over a black background.
                side_by_side(shadowed.premultiplied, image[..., :3],
                             os.path.join(args.images, f"lighting-vtk-{name}.png"))


if __name__ == "__main__":
    main()
