"""voxray against VTK's GPU ray caster on the same data, transfer functions and camera.

Every image test renders the scene with VTK first (``tests/vtk_reference.py``,
``vtkGPUVolumeRayCastMapper``: what a VTK user gets by default), takes the camera VTK ended up
with and hands exactly that camera to voxray, so both draw the identical projection. The ray
step (``sample_distance``) and the interpolation are set explicitly and identically on both.
``test_default_camera_matches_vtk`` checks separately that voxray's own default camera is VTK's
``ResetCamera`` + ``Azimuth`` + ``Elevation`` + ``OrthogonalizeViewUp`` camera.

Metric (see docs/vtk-comparison.md for the measured values and the reasons for the residuals)
--------------------------------------------------------------------------------------------
Both images are composited over a black background. The *foreground* is the set of pixels where
either renderer's alpha exceeds 1/255. Over the foreground, on the RGB channels, in 1/255 units:

* ``mad``:   mean absolute difference,
* ``p99``:   99th percentile of the absolute difference (sample-position effects on sharp edges
             are a few pixels of large difference; the percentile tolerates 1 % of them),
* ``bias``:  the largest |mean signed difference| of the three channels (a colour or brightness
             shift that the absolute metrics would spread thinly),
* ``alpha``: mean absolute difference of the alpha channel (voxray's premultiplied alpha
             against VTK's framebuffer alpha);

and over the whole image ``ssim``: skimage's structural similarity of the RGB images
(``data_range=1``, ``channel_axis=2``). A scene passes when every metric is inside its limit.

The limits are the measured values of each scene with a margin (about 1.5-2x), and
the negative controls at the bottom show that a 5-degree camera turn, a different transfer
function, a mirrored image and a clip plane facing the wrong way all fail them.

Residual differences (why the limits are not 0): VTK reads back 8 bit (every VTK value is a
multiple of 1/255); VTK's GPU mapper skips the sample at the volume entry and takes full steps
(t = k·Δ, k >= 1) while voxray anchors samples at the entry and weights by segment length, so
samples sit at different places on sharp edges; VTK's transfer-function table is looked up with
a sub-texel offset of up to half a table entry; VTK stops rays at alpha > 1 - 1/255, voxray at
1 - 1/1024; GPU trilinear filtering and gradients are computed in hardware precision.

Set ``VOXRAY_VTKCMP=/some/dir`` to save side-by-side PNGs (voxray | VTK | 8x difference) and
print the metrics of every scene; PNGs of a failing scene are always written to
``$TMPDIR/vtkcmp``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

import voxray
from vtk_reference import vtk_available, vtk_render

_OK, _WHY = vtk_available()
pytestmark = [pytest.mark.vtk, pytest.mark.skipif(not _OK, reason=_WHY)]

SIZE = (160, 160)  # (width, height) of most scenes
AZ, EL = 30.0, 20.0  # default view of the scenes, as camera moves after ResetCamera

# The CT head ("headsq" quarter, int16, 64x64x93, spacing 3.2 x 3.2 x 1.5): the classic VTK
# example transfer functions (skin translucent orange, bone opaque ivory).
CT_COLOR = [(0, 0.0, 0.0, 0.0), (500, 1.0, 0.5, 0.3), (1000, 1.0, 0.5, 0.3), (1150, 1.0, 1.0, 0.9)]
CT_OPACITY = [(0, 0.0), (500, 0.15), (1000, 0.15), (1150, 0.85)]
# The same with the skin a third more transparent: the "different TF" negative control.
CT_OPACITY_WRONG = [(0, 0.0), (500, 0.10), (1000, 0.10), (1150, 0.85)]

# CT angiography (ct-avm, float32 0..563, direction diag(-1, -1, 1)): vessels.
AVM_COLOR = [(0, 0.0, 0.0, 0.0), (150, 0.8, 0.4, 0.3), (300, 1.0, 1.0, 0.9), (563.2, 1.0, 1.0, 1.0)]
AVM_OPACITY = [(0, 0.0), (120, 0.0), (200, 0.05), (400, 0.6)]

# MIP of the CT head: grey ramp with an opacity ramp, so both colour and opacity of the maximum count.
MIP_COLOR = [(0, 0.0, 0.0, 0.0), (2500, 1.0, 1.0, 1.0)]
MIP_OPACITY = [(0, 0.0), (400, 0.3), (2500, 1.0)]

# ------------------------------------------------------------------------ limits per scene
# Each limit is the value measured on VTK 9.x (EGL, llvmpipe) with a margin; the measured values
# are listed in docs/vtk-comparison.md. Units: 1/255 for mad, p99, bias and alpha.
LIMITS_CT = dict(mad=2.0, p99=16.0, bias=1.8, alpha=2.5, ssim=0.995)  # measured 0.97, 8.8, 0.92, 1.35, 0.9985
LIMITS_CT_NEAREST = LIMITS_CT  # measured 1.04, 9.0, 0.94, 1.28, 0.9981
LIMITS_CT_SHADED = dict(mad=3.5, p99=42.0, bias=2.2, alpha=2.5, ssim=0.985)  # measured 2.46, 30, 1.39, 1.35, 0.991
LIMITS_SPHERE = dict(mad=0.7, p99=3.0, bias=0.5, alpha=0.3, ssim=0.999)  # measured <= 0.36, 1.3, 0.25, 0.005, 1.0
LIMITS_LABELS = dict(mad=1.0, p99=3.0, bias=0.7, alpha=1.0, ssim=0.999)  # measured 0.46, 1.0, 0.32, 0.53, 0.9999
LIMITS_MIP = dict(mad=0.8, p99=6.0, bias=0.3, alpha=1.0, ssim=0.995)  # measured <= 0.36, 3.7, 0.09, 0.52, 0.997
LIMITS_CLIP = dict(mad=2.5, p99=22.0, bias=2.0, alpha=2.5, ssim=0.995)  # measured <= 1.53, 13.4, 1.29, 1.64, 0.998
LIMITS_CLIP_SHADED = LIMITS_CT_SHADED  # measured 1.60, 22.5, 0.43, 1.21, 0.9975
LIMITS_ORIENTED = dict(mad=1.5, p99=12.0, bias=1.0, alpha=2.0, ssim=0.998)  # measured <= 0.70, 6.1, 0.49, 1.12, 0.9997
# faces clipped; measured <= 1.65, 13.7, 0.91, 1.17, 0.9989
LIMITS_ORIENTED_SHADED = dict(mad=3.0, p99=25.0, bias=1.5, alpha=2.0, ssim=0.995)


# ------------------------------------------------------------------------ helpers
def voxray_camera(cam: dict) -> voxray.Camera:
    """The camera VTK rendered with, as a voxray Camera (clipping range is VTK-internal)."""
    return voxray.Camera(
        position=cam["position"],
        focal_point=cam["focal_point"],
        view_up=cam["view_up"],
        view_angle=cam["view_angle"],
        parallel_projection=cam["parallel_projection"],
        parallel_scale=cam["parallel_scale"],
    )


def compare(vx: voxray.Image, vtk_image: np.ndarray) -> dict:
    """The metrics of the module docstring; ``vx`` is rendered over a black background."""
    structural_similarity = pytest.importorskip("skimage.metrics").structural_similarity
    a = vx.to_float()[..., :3].astype(np.float64)
    a_alpha = np.clip(vx.premultiplied[..., 3].astype(np.float64), 0.0, 1.0)
    b = vtk_image[..., :3].astype(np.float64)
    b_alpha = vtk_image[..., 3].astype(np.float64)
    fg = (a_alpha > 1.0 / 255) | (b_alpha > 1.0 / 255)
    assert fg.sum() > 500, f"only {fg.sum()} foreground pixels: the scene does not show"
    d = (a - b)[fg]
    return dict(
        mad=float(np.abs(d).mean() * 255),
        p99=float(np.percentile(np.abs(d), 99) * 255),
        bias=float(np.abs(d.mean(axis=0)).max() * 255),
        alpha=float(np.abs(a_alpha - b_alpha)[fg].mean() * 255),
        ssim=float(structural_similarity(a, b, channel_axis=2, data_range=1.0)),
    )


def failures(m: dict, limits: dict) -> list:
    """The metrics outside their limits (ssim is a lower bound, the rest upper bounds)."""
    out = []
    for key, lim in limits.items():
        bad = m[key] < lim if key == "ssim" else m[key] > lim
        if bad:
            out.append(f"{key}={m[key]:.4g} ({'<' if key == 'ssim' else '>'} {lim})")
    return out


def _save(name: str, vx: voxray.Image, vtk_image: np.ndarray, folder: Path) -> Path:
    from PIL import Image as PILImage

    folder.mkdir(parents=True, exist_ok=True)
    a = vx.to_float()[..., :3]
    b = vtk_image[..., :3]
    diff = np.clip(np.abs(a - b) * 8.0, 0.0, 1.0)
    row = np.concatenate([a, b, diff], axis=1)
    path = folder / f"{name}.png"
    PILImage.fromarray(np.round(row * 255).astype(np.uint8)).save(path)
    return path


def _report(name: str, m: dict) -> None:
    if os.environ.get("VOXRAY_VTKCMP"):
        print(f"\n[vtkcmp] {name}: " + ", ".join(f"{k}={v:.4g}" for k, v in m.items()))


def check(name: str, vx: voxray.Image, vtk_image: np.ndarray, limits: dict) -> dict:
    """Asserts that voxray's image matches VTK's within ``limits``; returns the metrics."""
    m = compare(vx, vtk_image)
    report = os.environ.get("VOXRAY_VTKCMP")
    if report:
        _save(name, vx, vtk_image, Path(report))
    _report(name, m)
    bad = failures(m, limits)
    if bad:
        path = _save(name, vx, vtk_image, Path(tempfile.gettempdir()) / "vtkcmp")
        pytest.fail(f"{name}: voxray differs from VTK: {', '.join(bad)}; all metrics {m}; "
                    f"side by side (voxray | VTK | 8x diff) in {path}")
    return m


def render_pair(vol: voxray.Volume, *, color, opacity, blend="composite", interpolation="linear",
                shade=False, sample_distance, clip_planes=(), size=SIZE, camera=None,
                azimuth=AZ, elevation=EL, zoom=1.0, vtk_kwargs=None, **vx_kwargs):
    """Renders the scene with VTK's GPU mapper, then with voxray through VTK's camera.

    Returns (voxray Image, VTK image, VTK camera dict).
    """
    kw = dict(vtk_kwargs or {})
    if camera is None:
        kw.update(azimuth=azimuth, elevation=elevation, zoom=zoom)
    else:
        kw.update(camera=camera)
    ref = vtk_render(
        np.asarray(vol.array),
        spacing=vol.spacing,
        origin=vol.origin,
        direction=None if np.array_equal(vol.direction, np.eye(3)) else vol.direction,
        color_points=color,
        opacity_points=opacity,
        blend=blend,
        interpolation=interpolation,
        shade=shade,
        sample_distance=sample_distance,
        clip_planes=clip_planes,
        size=size,
        mapper="gpu",
        **kw,
    )
    img = voxray.render(
        vol,
        color=voxray.ColorTF(color),
        opacity=voxray.OpacityTF(opacity),
        blend=blend,
        interpolation=interpolation,
        shade=shade,
        sample_distance=sample_distance,
        clip_planes=[(tuple(o), tuple(n)) for o, n in clip_planes],
        camera=voxray_camera(ref["camera"]),
        size=size,
        **vx_kwargs,
    )
    return img, ref["image"], ref["camera"]


# ------------------------------------------------------------------------ data
@pytest.fixture(scope="module")
def head(shared_data) -> voxray.Volume:
    """VTK's headsq CT (quarter resolution), read with voxray.read."""
    return voxray.read(shared_data / "vtk-headsq-ct" / "quarter.nhdr")


@pytest.fixture(scope="module")
def frog(shared_data):
    """The frog tissue label field, every second voxel (250 x 235 x 68, spacing 2 x 2 x 3)."""
    full = voxray.read(shared_data / "vtk-frogtissue-labels" / "frogtissue.mhd")
    arr = np.ascontiguousarray(np.asarray(full.array)[::2, ::2, ::2])
    vol = voxray.Volume(arr, spacing=tuple(2 * s for s in full.spacing), origin=full.origin)
    return vol, shared_data / "vtk-frogtissue-labels" / "colorfile.txt"


@pytest.fixture(scope="module")
def avm(shared_data) -> voxray.Volume:
    """CT angiography with its NIfTI direction diag(-1, -1, 1), every second voxel."""
    full = voxray.read(shared_data / "ct-avm" / "CT_AVM.nii.gz")
    assert not np.array_equal(full.direction, np.eye(3)), "ct-avm should have a non-identity direction"
    arr = np.ascontiguousarray(np.asarray(full.array)[::2, ::2, ::2])
    return voxray.Volume(arr, spacing=tuple(2 * s for s in full.spacing), origin=full.origin,
                         direction=full.direction)


def _oblique_rotation() -> np.ndarray:
    """A proper rotation, 30 deg about z, then 20 deg about y, then -15 deg about x."""
    def rot(axis, deg):
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        i, j = [k for k in range(3) if k != axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    return rot(2, 30) @ rot(1, 20) @ rot(0, -15)


def _inset_planes(vol: voxray.Volume, inset: float = 1.5) -> list:
    """Six world-space clip planes ``inset`` voxels inside the volume's faces.

    Used where a test is about something else than the gradient at the faces, which differs
    between VTK and voxray (test_gradient_at_volume_faces).
    """
    w = np.asarray(vol.world_from_index)
    dims = np.asarray(vol.dims, float)
    planes = []
    for axis in range(3):
        for sign, at in ((1.0, inset), (-1.0, dims[axis] - 1 - inset)):
            idx = (dims - 1) / 2
            idx[axis] = at
            normal = sign * w[:3, axis] / np.linalg.norm(w[:3, axis])
            planes.append((tuple((w @ np.r_[idx, 1.0])[:3]), tuple(normal)))
    return planes


# ------------------------------------------------------------------------ camera
@pytest.mark.parametrize(
    "dims,spacing,origin,direction,size,azimuth,elevation",
    [
        ((64, 64, 93), (3.2, 3.2, 1.5), (0, 0, 0), None, (160, 160), 30, 20),
        ((64, 64, 93), (3.2, 3.2, 1.5), (0, 0, 0), None, (200, 120), 0, 0),
        ((40, 30, 20), (1.0, 0.7, 2.5), (-12.5, 40, 3), None, (120, 200), -45, 60),  # tall window
        ((40, 30, 20), (1.0, 0.7, 2.5), (5, -7, 11), "oblique", (180, 150), 170, -35),
        ((128, 121, 77), (1.44, 1.44, 2.0), (73.4, 69.7, -64.1), "flipxy", (160, 160), 90, 89),
    ],
)
def test_default_camera_matches_vtk(dims, spacing, origin, direction, size, azimuth, elevation):
    """voxray's Camera.looking_at = VTK's ResetCamera + Azimuth + Elevation + OrthogonalizeViewUp.

    Metric: position, focal point and view up agree within 1e-6 relative (relative to the camera
    distance for the points, absolute 1e-6 for the unit view up); view angle and parallel scale
    within 1e-6 relative. Also the bounds voxray computes are VTK's.
    """
    d = {None: None, "oblique": _oblique_rotation(), "flipxy": np.diag([-1.0, -1.0, 1.0])}[direction]
    nx, ny, nz = dims
    arr = np.zeros((nz, ny, nx), np.uint8)
    arr[0, 0, 0] = 1  # a data range for VTK's tables; the volume is transparent anyway
    ref = vtk_render(arr, spacing=spacing, origin=origin, direction=d, size=size,
                     azimuth=azimuth, elevation=elevation, opacity_points=[(0, 0.0), (1, 0.0)])
    vc = ref["camera"]
    vol = voxray.Volume(arr, spacing=spacing, origin=origin, direction=d)
    cam = voxray.Camera.looking_at(vol.bounds, aspect=size[0] / size[1], azimuth=azimuth, elevation=elevation)
    dist = float(np.linalg.norm(np.subtract(vc["position"], vc["focal_point"])))
    np.testing.assert_allclose(cam.focal_point, vc["focal_point"], rtol=1e-6, atol=1e-6 * dist)
    np.testing.assert_allclose(cam.position, vc["position"], rtol=1e-6, atol=1e-6 * dist)
    np.testing.assert_allclose(cam.view_up, vc["view_up"], rtol=1e-6, atol=1e-6)
    assert cam.view_angle == pytest.approx(vc["view_angle"], rel=1e-6)
    assert cam.parallel_scale == pytest.approx(vc["parallel_scale"], rel=1e-6)
    assert bool(cam.parallel_projection) == vc["parallel_projection"]
    # And rendering with no camera at all uses that same camera.
    img = voxray.render(vol, size=size, azimuth=azimuth, elevation=elevation)
    np.testing.assert_allclose(img.camera.position, vc["position"], rtol=1e-6, atol=1e-6 * dist)


# ------------------------------------------------------------------------ (a) CT composite
@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
def test_ct_composite(head, interpolation):
    """(a) Continuous CT, composite, unshaded. Limits LIMITS_CT (measured mad ~1.0, p99 ~9)."""
    img, ref, _ = render_pair(head, color=CT_COLOR, opacity=CT_OPACITY, interpolation=interpolation,
                              sample_distance=0.5 * min(head.spacing))
    check(f"ct_composite_{interpolation}", img, ref,
          LIMITS_CT if interpolation == "linear" else LIMITS_CT_NEAREST)


def test_ct_composite_shaded(head):
    """Composite with Phong shading (VTK's default headlight). Limits LIMITS_CT_SHADED.

    Shading doubles the residual: the gradients of a noisy CT differ with the sample positions
    (entry-anchored vs entry + one step) and GPU filtering precision. On a smooth synthetic
    sphere shading agrees to mad 0.03/255, so the lighting model itself matches.
    """
    img, ref, _ = render_pair(head, color=CT_COLOR, opacity=CT_OPACITY, shade=True,
                              sample_distance=0.5 * min(head.spacing))
    check("ct_composite_shaded", img, ref, LIMITS_CT_SHADED)


def test_shading_of_smooth_sphere():
    """Lighting model alone: a smooth, opaque, anisotropically sampled ball; diffuse and specular.

    Limits LIMITS_SPHERE. The ball is the same in world space with any sample positions, so
    this isolates the lighting model (headlight, two-sided, Phong cos(2θ)^p, gradient by
    central differences with anisotropic spacing) from the noise of real CT gradients.
    """
    sp, dims = (3.2, 3.2, 1.5), (64, 64, 93)
    z, y, x = np.mgrid[0:dims[2], 0:dims[1], 0:dims[0]].astype(np.float32)
    c = [(d - 1) / 2 * s for d, s in zip(dims, sp)]
    r = np.sqrt((x * sp[0] - c[0]) ** 2 + (y * sp[1] - c[1]) ** 2 + (z * sp[2] - c[2]) ** 2)
    vol = voxray.Volume(np.clip(1000 * (1 - r / 65), 0, 1000).astype(np.float32), spacing=sp)
    white = [(0, 1.0, 1.0, 1.0), (1000, 1.0, 1.0, 1.0)]
    step = [(0, 0.0), (300, 0.0), (301, 1.0), (1000, 1.0)]
    for name, light in [("diffuse", dict(ambient=0.0, diffuse=1.0, specular=0.0)),
                        ("specular", dict(ambient=0.0, diffuse=0.0, specular=1.0))]:
        img, ref, _ = render_pair(vol, color=white, opacity=step, shade=True, sample_distance=0.75,
                                  vtk_kwargs=light, **light)
        check(f"sphere_{name}", img, ref, LIMITS_SPHERE)


def test_gradient_at_volume_faces():
    """Shading normals within a voxel of the volume's faces: a documented, deliberate difference.

    VTK's GPU mapper takes the central difference (f(p + h) - f(p - h)) / 2h with the 3D texture
    clamped to the edge, so at a face the outward component is the one-sided difference divided
    by the *full* 2h: it shrinks to half and the normal tilts towards the face. voxray divides the
    one-sided difference by the distance it spans (volume.rs ``voxel_difference``), so a linear
    field has its exact gradient everywhere, faces and crop cuts included.
    Scene: the ramp f = 10 x + 10 z, opaque white, diffuse only, seen from +z in parallel
    projection: the first sample lies on the top face, where the true normal is 45 degrees from
    the view (n.l = 0.707). Asserted: interior (rays clipped 2 voxels below the face) both give
    0.707 within 2/255; at the face voxray keeps 0.707 while VTK drops to ~0.46 (the clamped
    central difference gives 0.447), so the two differ by more than 0.2 there.
    """
    n = 32
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
    vol = voxray.Volume(10 * x + 10 * z)
    white = [(0, 1.0, 1.0, 1.0), (1000, 1.0, 1.0, 1.0)]
    opaque = [(0, 1.0), (1000, 1.0)]
    light = dict(ambient=0.0, diffuse=1.0, specular=0.0)
    c = (n - 1) / 2
    cam = dict(position=(c, c, 200.0), focal_point=(c, c, c), view_up=(0, 1, 0), view_angle=30.0,
               parallel_projection=True, parallel_scale=n / 2)
    for name, planes in [("interior", [((0, 0, n - 3.0), (0, 0, -1.0))]), ("face", [])]:
        img, ref, _ = render_pair(vol, color=white, opacity=opaque, shade=True, sample_distance=0.05,
                                  clip_planes=planes, camera=cam, size=(64, 64), vtk_kwargs=light, **light)
        mine = img.to_float()[24:40, 24:40, 0]
        theirs = ref[24:40, 24:40, 0]
        _report(f"ramp_{name}", dict(voxray=float(mine.mean()), vtk=float(theirs.mean())))
        assert mine.mean() == pytest.approx(1 / np.sqrt(2), abs=2 / 255), f"{name}: voxray n.l {mine.mean():.3f}"
        if name == "interior":
            assert theirs.mean() == pytest.approx(1 / np.sqrt(2), abs=2 / 255)
        else:
            assert theirs.mean() < 0.5, f"VTK's face normal is no longer tilted (n.l {theirs.mean():.3f}); update the docs"


# ------------------------------------------------------------------------ (b) labels
@pytest.mark.parametrize("opacity", [0.3, 1.0])
def test_frog_labels(frog, opacity):
    """(b) Label field with its colour file, nearest interpolation. Limits LIMITS_LABELS.

    VTK: per-label plateaus in the colour/opacity TFs (vtk_reference's ``labels=``), nearest.
    voxray: LabelTable.from_colorfile, interpolation="nearest", stray ids hidden like VTK's
    unlisted ids. Under nearest, classify-first on and off give the same image (checked
    exactly). Measured: opacity 1 identical up to float rounding, 0.3 mad 0.46, p99 1.0.
    """
    vol, colorfile = frog
    table = voxray.LabelTable.from_colorfile(colorfile, opacity=opacity, missing="hide")
    labels = {lab: table.rgba(lab) for lab in table.labels() if table.rgba(lab)[3] > 0}
    assert len(labels) == 15
    sd = 0.5 * min(vol.spacing)
    ref = vtk_render(np.asarray(vol.array), spacing=vol.spacing, origin=vol.origin, labels=labels,
                     interpolation="nearest", sample_distance=sd, azimuth=AZ, elevation=EL, zoom=1.8,
                     size=(192, 160))
    cam = voxray_camera(ref["camera"])
    imgs = [voxray.render(vol, labels=table, interpolation="nearest", classify_first=cf, sample_distance=sd,
                          camera=cam, size=(192, 160)) for cf in (True, False)]
    np.testing.assert_array_equal(imgs[0].premultiplied, imgs[1].premultiplied)
    check(f"frog_labels_{opacity}", imgs[0], ref["image"], LIMITS_LABELS)


# ------------------------------------------------------------------------ (c) MIP
@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
@pytest.mark.parametrize("parallel", [False, True])
def test_ct_mip(head, interpolation, parallel):
    """(c) Maximum intensity projection; also with a parallel projection. Limits LIMITS_MIP.

    Measured mad <= 0.36, p99 <= 3.7. With nearest a few pixels on voxel boundaries differ a lot
    (the maximum jumps between neighbouring voxels); the percentile absorbs them.
    """
    camera = None
    if parallel:
        # The same view in parallel projection: take VTK's reset camera of the head (ResetCamera
        # also sets the parallel scale) from a tiny render of the same aspect, switch projection.
        base = vtk_render(np.asarray(head.array), spacing=head.spacing, color_points=MIP_COLOR,
                          opacity_points=MIP_OPACITY, blend="mip", sample_distance=0.75,
                          size=(16, 16), azimuth=AZ, elevation=EL)
        camera = dict(base["camera"], parallel_projection=True)
        camera.pop("clipping_range")
    img, ref, _ = render_pair(head, color=MIP_COLOR, opacity=MIP_OPACITY, blend="mip",
                              interpolation=interpolation, sample_distance=0.5 * min(head.spacing),
                              camera=camera, size=SIZE)
    check(f"ct_mip_{interpolation}_{'parallel' if parallel else 'perspective'}", img, ref, LIMITS_MIP)


# ------------------------------------------------------------------------ (d) clipping
@pytest.mark.parametrize(
    "normal,shade",
    [((-1.0, 0.0, 0.0), False), ((0.0, 1.0, 0.0), False), ((0.6, 0.0, -0.8), True)],
)
def test_ct_clip_plane_through_centre(head, normal, shade):
    """(d) A clip plane through the volume centre; VTK keeps n.(p - o) >= 0. LIMITS_CLIP(_SHADED)."""
    planes = [(head.center, normal)]
    img, ref, _ = render_pair(head, color=CT_COLOR, opacity=CT_OPACITY, shade=shade, clip_planes=planes,
                              sample_distance=0.5 * min(head.spacing))
    check(f"ct_clip_{normal}_{'shaded' if shade else 'unshaded'}", img, ref,
          LIMITS_CLIP_SHADED if shade else LIMITS_CLIP)


# ------------------------------------------------------------------------ orientation
def test_oriented_avm_unshaded(avm):
    """A NIfTI with direction diag(-1, -1, 1), on the GPU mapper (which applies the direction).

    Unshaded, because VTK's GPU shading does not rotate gradients by the direction matrix (see
    test_oriented_shaded_vs_user_matrix). Limits LIMITS_ORIENTED (measured mad 0.27).
    """
    img, ref, _ = render_pair(avm, color=AVM_COLOR, opacity=AVM_OPACITY, sample_distance=0.5 * min(avm.spacing))
    check("avm_oriented_unshaded", img, ref, LIMITS_ORIENTED)


def test_oriented_oblique_unshaded(head):
    """An oblique rotation as direction, plus an origin, on the GPU mapper. LIMITS_ORIENTED."""
    vol = voxray.Volume(np.asarray(head.array), spacing=head.spacing, origin=(10.0, -20.0, 5.0),
                        direction=_oblique_rotation())
    img, ref, _ = render_pair(vol, color=CT_COLOR, opacity=CT_OPACITY, sample_distance=0.5 * min(vol.spacing))
    check("head_oblique_unshaded", img, ref, LIMITS_ORIENTED)


@pytest.mark.parametrize("case", ["avm", "oblique", "mirrored"])
def test_oriented_shaded_vs_user_matrix(head, avm, case):
    """Shaded oriented volumes against VTK with the pose as vtkVolume user matrix.

    VTK's GPU mapper lights an image with a direction matrix as if the gradients were not
    rotated (vtk_reference.py docstring; reproduced: ct-avm shaded with the direction on the
    image is mad 25/255 from VTK with the same pose as user matrix, the oblique head 10.5/255,
    while unshaded the two VTK renders are identical). With the same pose given as the
    user matrix (``direction_as_user_matrix=True``) VTK shades correctly, so that is the
    reference. "mirrored" has a det -1 direction, for which VTK's GPU mapper with the direction
    on the image draws almost nothing (its proxy box turns inside out under back-face culling);
    as a user matrix it renders fine. Limits LIMITS_ORIENTED_SHADED.
    """
    if case == "avm":
        vol, color, opacity = avm, AVM_COLOR, AVM_OPACITY
    else:
        d = _oblique_rotation() if case == "oblique" else np.diag([-1.0, 1.0, 1.0]) @ _oblique_rotation()
        vol = voxray.Volume(np.asarray(head.array), spacing=head.spacing, origin=(10.0, -20.0, 5.0), direction=d)
        color, opacity = CT_COLOR, CT_OPACITY
    # The faces are clipped 1.5 voxels inwards in both renderers: the gradient at the faces is a
    # known, separately tested difference (test_gradient_at_volume_faces) that would otherwise
    # dominate here (mirrored: mad 3.3, bias 2.3 unclipped, 1.7 and 0.9 clipped).
    img, ref, _ = render_pair(vol, color=color, opacity=opacity, shade=True, sample_distance=0.5 * min(vol.spacing),
                              clip_planes=_inset_planes(vol), vtk_kwargs=dict(direction_as_user_matrix=True))
    check(f"{case}_oriented_shaded_usermatrix", img, ref, LIMITS_ORIENTED_SHADED)


# ------------------------------------------------------------------------ negative controls
def test_negative_controls_fail_the_metric(head):
    """The metric is not too loose: deliberately wrong voxray images must fail LIMITS_CT.

    Each wrong image is compared with the correct VTK image of test_ct_composite[linear]:
    a 5-degree azimuth (and a 5-degree elevation) turn of the camera, the skin opacity 0.15 ->
    0.10, the image mirrored left-right, and the camera upside down (view up negated).
    """
    sd = 0.5 * min(head.spacing)
    img, ref, cam = render_pair(head, color=CT_COLOR, opacity=CT_OPACITY, sample_distance=sd)
    assert not failures(compare(img, ref), LIMITS_CT)  # the control itself passes

    def vx(camera=None, opacity=CT_OPACITY):
        return voxray.render(head, color=voxray.ColorTF(CT_COLOR), opacity=voxray.OpacityTF(opacity),
                             sample_distance=sd, camera=camera or voxray_camera(cam), size=SIZE)

    turned = voxray_camera(cam)
    turned.azimuth(5.0)
    raised = voxray_camera(cam)
    raised.elevation_orthogonal(5.0)
    upside_down = voxray_camera(dict(cam, view_up=tuple(-v for v in cam["view_up"])))
    mirrored = vx()
    mirrored.premultiplied = np.ascontiguousarray(mirrored.premultiplied[:, ::-1])
    wrong = {
        "azimuth+5": vx(camera=turned),
        "elevation+5": vx(camera=raised),
        "skin opacity 0.10": vx(opacity=CT_OPACITY_WRONG),
        "mirrored": mirrored,
        "upside down": vx(camera=upside_down),
    }
    # And the looser shaded limits still catch a 5-degree turn.
    img_s, ref_s, cam_s = render_pair(head, color=CT_COLOR, opacity=CT_OPACITY, shade=True, sample_distance=sd)
    turned_s = voxray_camera(cam_s)
    turned_s.azimuth(5.0)
    bad_s = voxray.render(head, color=voxray.ColorTF(CT_COLOR), opacity=voxray.OpacityTF(CT_OPACITY), shade=True,
                          sample_distance=sd, camera=turned_s, size=SIZE)
    m = compare(bad_s, ref_s)
    _report("negative shaded azimuth+5", m)
    assert failures(m, LIMITS_CT_SHADED), f"a 5-degree turn passes the shaded metric {m}"
    for name, bad in wrong.items():
        m = compare(bad, ref)
        _report(f"negative {name}", m)
        assert failures(m, LIMITS_CT), f"{name} passes the CT metric {m}: the limits are too loose"


def test_negative_control_clip_side_and_labels(head, frog):
    """A clip plane with the normal flipped fails LIMITS_CLIP; swapped label colours fail LIMITS_LABELS."""
    sd = 0.5 * min(head.spacing)
    planes = [(head.center, (-1.0, 0.0, 0.0))]
    img, ref, cam = render_pair(head, color=CT_COLOR, opacity=CT_OPACITY, clip_planes=planes, sample_distance=sd)
    flipped = voxray.render(head, color=voxray.ColorTF(CT_COLOR), opacity=voxray.OpacityTF(CT_OPACITY),
                            sample_distance=sd, clip_planes=[(head.center, (1.0, 0.0, 0.0))],
                            camera=voxray_camera(cam), size=SIZE)
    assert not failures(compare(img, ref), LIMITS_CLIP)
    m = compare(flipped, ref)
    _report("negative clip normal flipped", m)
    assert failures(m, LIMITS_CLIP), f"the wrong clip side passes the metric {m}"

    vol, colorfile = frog
    table = voxray.LabelTable.from_colorfile(colorfile, opacity=0.3, missing="hide")
    labels = {lab: table.rgba(lab) for lab in table.labels() if table.rgba(lab)[3] > 0}
    ref = vtk_render(np.asarray(vol.array), spacing=vol.spacing, labels=labels, interpolation="nearest",
                     sample_distance=1.0, azimuth=AZ, elevation=EL, zoom=1.8, size=(192, 160))
    # Swap the colours of skeleton (13) and liver (10): a classification that is off by a table row.
    swapped = voxray.LabelTable.from_colorfile(colorfile, opacity=0.3, missing="hide")
    swapped.set_color(13, table.rgba(10)[:3]).set_color(10, table.rgba(13)[:3])
    bad = voxray.render(vol, labels=swapped, interpolation="nearest", sample_distance=1.0,
                        camera=voxray_camera(ref["camera"]), size=(192, 160))
    m = compare(bad, ref["image"])
    _report("negative labels 10<->13 swapped", m)
    assert failures(m, LIMITS_LABELS), f"swapped label colours pass the metric {m}"
