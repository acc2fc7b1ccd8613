"""voxray's GPU path against VTK's vtkGPUVolumeRayCastMapper (EGL) and pygfx, same scenes, one run.

Usage (from the repository root)::

    .venv/bin/python bench/gpu.py                                  # every scene, 1024^2 and 512^2
    .venv/bin/python bench/gpu.py --scenes synth-composite synth-mip --sizes 256 --frames 3   # smoke run
    .venv/bin/python bench/gpu.py --n 256,512 --size 1024          # the synthetic volume at given sides

The scenes are bench/run.py's (synthetic 256^3 blobs, MNI152, CT_AVM, the frog labels; composite,
MIP, shaded) with its transfer functions and camera path (reset, azimuth 30, elevation 20, then
+36 degrees a frame), sample distance the smallest spacing, linear interpolation. Renderers:

- ``voxray``: voxray's GPU ray caster (``--backend``, "gpu" by default: a hardware GPU, else
  lavapipe) in its default sampling mode; ``voxray-noskip``: the same without empty-space
  skipping (the same image); ``voxray-exact`` and ``voxray-fast``: the sampling modes named
  (``render(..., exact=True/False)``: trilinear samples blended by hand, or by the texture unit);
- ``voxray-bricked`` (only when named in ``--renderers``): voxray's GPU ray caster with the volume
  bricked (a brick pool and page table, as for volumes past the 3D texture limit; the same image),
  forced for volumes longer than ``--brick-above`` voxels;
- ``voxray-unpacked`` (only when named): the exact mode with one voxel a texel, not the packed
  cells it uses on software adapters (``_core._gpu_testing(packing="never")``; the same image);
- ``vtk``: VTK's vtkGPUVolumeRayCastMapper through EGL (tests/vtk_reference.py);
- ``pygfx``: pygfx's volume ray casting (wgpu, offscreen, on the adapter wgpu-py picks: the same
  lavapipe here). pygfx 0.17 has MIP, MinIP and isosurface modes but no composite with an opacity
  transfer function, so it runs the MIP scenes only.

For each it prints the first frame (the upload and pipeline set-up included) and the median
(min-max) ms of the following frames, and the ratio to voxray. The adapter each used is printed.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))
import run  # noqa: E402

import voxray  # noqa: E402

RENDERERS = ("voxray", "voxray-noskip", "voxray-exact", "voxray-fast", "vtk", "pygfx")
#: `render(..., exact=...)` of each voxray renderer.
EXACT = {"voxray": None, "voxray-noskip": None, "voxray-exact": True, "voxray-fast": False}
# Run only when named: the brick pool forced on a volume that fits one texture; the exact mode
# with one voxel a texel (no packed cells, which it uses on software adapters).
BRICKED = ("voxray-bricked", "voxray-unpacked")


def load(scene, n):
    """(array, spacing, origin, rescale) of a scene; ``n`` replaces the synthetic volume's side."""
    if scene["data"] == "synth" and n is not None:
        return run._synthetic_blobs(n), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0)
    return run.load_stored(scene["data"])


def voxray_frames(scene, data, frames, size, backend, skipping, exact=None):
    arr, spacing, origin, rescale = data
    vol = voxray.Volume(arr, spacing=spacing, origin=origin, rescale_slope=rescale[0], rescale_intercept=rescale[1])
    _, xk = run.scene_tf(scene)
    kw = dict(xk, size=(size, size), sample_distance=float(min(spacing)), blend=scene["blend"], shade=scene["shade"],
              backend=backend, empty_space_skipping=skipping)
    if exact is not None:
        kw["exact"] = exact
    cam = voxray.Camera.looking_at(vol.bounds, aspect=1.0, azimuth=run.AZIMUTH0, elevation=run.ELEVATION0)
    seconds = []
    for k in range(frames + 1):
        if k > 1:
            cam.azimuth(run.ORBIT_STEP)
        start = time.perf_counter()
        img = voxray.render(vol, camera=cam, **kw)
        seconds.append(time.perf_counter() - start)
    return seconds, img.backend


def bricked_frames(scene, data, frames, size, backend, brick_above):
    """voxray_frames with the GPU renderer bricking volumes longer than ``brick_above`` voxels
    (a fresh device: the first frame compiles the pipeline again)."""
    from voxray import _core

    if backend not in ("gpu", "gpu-software"):
        return None, f"bricking is a GPU engine's (--backend {backend})"
    _core._gpu_testing(backend, brick_above=brick_above)
    try:
        seconds, who = voxray_frames(scene, data, frames, size, backend, True)
    finally:
        _core._gpu_testing(backend)
    return seconds, f"{who}, bricked above {brick_above}"


def unpacked_frames(scene, data, frames, size, backend):
    """voxray_frames in the exact mode with the GPU renderer never packing cells (a fresh device:
    the first frame compiles the pipeline again)."""
    from voxray import _core

    if backend not in ("gpu", "gpu-software"):
        return None, f"packing is a GPU engine's (--backend {backend})"
    _core._gpu_testing(backend, packing="never")
    try:
        seconds, who = voxray_frames(scene, data, frames, size, backend, True, True)
    finally:
        _core._gpu_testing(backend)
    return seconds, f"{who}, unpacked"


def vtk_frames(scene, data, frames, size):
    from vtk_reference import vtk_available, vtk_render

    ok, why = vtk_available()
    if not ok:
        return None, f"VTK unavailable: {why}"
    arr, spacing, origin, rescale = data
    vk, _ = run.scene_tf(scene)
    if rescale != (1.0, 0.0):
        slope, intercept = rescale
        vk = {k: [((p[0] - intercept) / slope, *p[1:]) for p in v] for k, v in vk.items()}
    out = vtk_render(arr, spacing=spacing, origin=origin, direction=None, blend=scene["blend"], interpolation="linear",
                     shade=scene["shade"], sample_distance=float(min(spacing)), azimuth=run.AZIMUTH0,
                     elevation=run.ELEVATION0, size=(size, size), mapper="gpu", frames=frames + 1,
                     orbit_step_deg=run.ORBIT_STEP, **vk)
    return list(out["seconds"]), out["gl_renderer"]


def pygfx_frames(scene, data, frames, size):
    if scene["blend"] != "mip":
        return None, "pygfx 0.17 has no composite volume mode (MIP, MinIP and iso only)"
    try:
        import pygfx as gfx
        from rendercanvas.offscreen import RenderCanvas
    except ImportError as e:
        return None, f"pygfx unavailable: {e}"
    arr, spacing, origin, _ = data
    canvas = RenderCanvas(size=(size, size), pixel_ratio=1)
    renderer = gfx.renderers.WgpuRenderer(canvas)
    world = gfx.Scene()
    lo, hi = float(arr.min()), float(arr.max())
    tex = gfx.Texture(np.ascontiguousarray(arr, dtype=np.float32), dim=3)
    vol = gfx.Volume(gfx.Geometry(grid=tex), gfx.VolumeMipMaterial(clim=(lo, hi), map=gfx.cm.viridis))
    vol.local.scale = tuple(float(s) for s in spacing)
    world.add(vol)
    camera = gfx.PerspectiveCamera(30, 1)
    # The bench's path: azimuth 30 and elevation 20 from the front, then +36 degrees about the
    # volume's vertical axis a frame.
    nz, ny, nx = arr.shape
    centre = np.array([(nx - 1) * spacing[0], (ny - 1) * spacing[1], (nz - 1) * spacing[2]]) / 2
    radius = 0.5 * float(np.linalg.norm(2 * centre)) / math.sin(math.radians(15.0))
    seconds = []
    for k in range(frames + 1):
        az = math.radians(run.AZIMUTH0 + run.ORBIT_STEP * max(0, k - 1))
        el = math.radians(run.ELEVATION0)
        offset = radius * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        camera.local.position = tuple(centre + offset)
        camera.look_at(tuple(centre))
        start = time.perf_counter()
        canvas.request_draw(lambda: renderer.render(world, camera))
        np.asarray(canvas.draw())
        seconds.append(time.perf_counter() - start)
    info = gfx.renderers.wgpu.get_shared().adapter.info
    return seconds, f"{info.get('device', '?')} ({info.get('backend_type', '?')})"


def fmt(seconds):
    rest = [s * 1000 for s in seconds[1:]] or [seconds[0] * 1000]
    return f"first {seconds[0] * 1000:9.1f}  then {statistics.median(rest):9.2f} ({min(rest):.2f}-{max(rest):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="*", default=None, help=f"of {', '.join(run.SCENES)} (default: all)")
    parser.add_argument("--n", default=None, help="synthetic volume sides, comma-separated (synthetic scenes only)")
    parser.add_argument("--sizes", default="1024,512", help="image sides, comma-separated")
    parser.add_argument("--size", type=int, default=None, help="one image side (overrides --sizes)")
    parser.add_argument("--frames", type=int, default=8, help="frames after the first")
    parser.add_argument("--backend", default="gpu", choices=["gpu", "gpu-software", "auto", "cpu"])
    parser.add_argument("--renderers", default=",".join(RENDERERS),
                        help=f"comma-separated, of {', '.join(RENDERERS + BRICKED)}")
    parser.add_argument("--brick-above", type=int, default=64,
                        help="voxray-bricked: brick volumes longer than this many voxels (default 64)")
    args = parser.parse_args()
    renderers = [r for r in args.renderers.split(",") if r]
    unknown = set(renderers) - set(RENDERERS + BRICKED)
    if unknown:
        parser.error(f"unknown renderers {sorted(unknown)}; choose from {', '.join(RENDERERS + BRICKED)}")
    sizes = [args.size] if args.size else [int(s) for s in args.sizes.split(",")]
    names = args.scenes or (["synth-composite", "synth-mip"] if args.n else list(run.SCENES))
    sides = [int(s) for s in args.n.split(",")] if args.n else [None]
    print(f"voxray {voxray.__version__}, revision {run.code_state()}")
    for name in names:
        scene = run.SCENES[name]
        for n in sides if scene["data"] == "synth" else [None]:
            data = load(scene, n)
            title = f"{name} ({'x'.join(map(str, data[0].shape[::-1]))} {data[0].dtype})"
            for size in sizes:
                print(f"{title} at {size}^2, ms per frame")
                times = {}
                for r in renderers:
                    if r in EXACT:
                        got, who = voxray_frames(scene, data, args.frames, size, args.backend, r != "voxray-noskip",
                                                 EXACT[r])
                    elif r == "voxray-bricked":
                        got, who = bricked_frames(scene, data, args.frames, size, args.backend, args.brick_above)
                    elif r == "voxray-unpacked":
                        got, who = unpacked_frames(scene, data, args.frames, size, args.backend)
                    elif r == "vtk":
                        got, who = vtk_frames(scene, data, args.frames, size)
                    else:
                        got, who = pygfx_frames(scene, data, args.frames, size)
                    if got is None:
                        print(f"  {r:<14} {who}")
                        continue
                    times[r] = statistics.median(got[1:] or got)
                    print(f"  {r:<14} {fmt(got)}   [{who}]")
                if "voxray" in times:
                    ratios = [f"{r}/voxray {t / times['voxray']:.2f}" for r, t in times.items() if r != "voxray"]
                    if ratios:
                        print("  " + ", ".join(ratios))
                sys.stdout.flush()


if __name__ == "__main__":
    main()
