"""Scenes of two volumes against VTK's ``vtkMultiVolume`` (``vtkGPUVolumeRayCastMapper``, EGL).

VTK's multi-volume path (``tests/vtk_reference.py`` ``vtk_render_multi``) puts input ``n`` on
mapper port ``n`` with its own ``vtkVolume`` (property and user matrix) registered through
``vtkMultiVolume.SetVolume(volume, n)``, and marches one ray through the union box. At every
step it samples each input, in port order, and composites each sample front to back before the
next input's (the GLSL that VTK 9.7 generates, ``ShadingMultipleInputs`` in
``vtkVolumeShaderComposer.h``): that is voxray's ``overlap="over"`` with the layers in port
order, so VTK's picture depends on the input order. ``test_vtk_composites_inputs_over_in_port_order``
shows that this rule, and neither ``"mix"`` nor the reversed order, reproduces VTK.

Where VTK is right (``test_two_volumes_match_vtk``) both renderers get the same data, transfer
functions, camera (VTK's, handed to voxray) and the same explicit sample distance, and must agree
within ``LIMITS_MV``: the smooth-volume limits of the single-volume comparison
(``LIMITS_SPHERE`` in ``tests/test_vs_vtk.py``, docs/vtk-comparison.md), because one step of the
multi-volume shader is the single-volume arithmetic (same TF tables, same compositing); only
where the shared sample grid starts differs (VTK: one step inside the union box; voxray: at the
first layer entry), the same kind of sample-placement residual as for one volume.

Where VTK is wrong, the voxray side is checked against an analytic answer and VTK's deviation is
asserted, so that a fix on either side is noticed (docs/vtk-multivolume.md has the images):

* ``test_half_voxel_beyond_point_bounds``: inside the union box VTK samples every input half a
  voxel beyond its point bounds (its single-volume mapper does not);
* ``test_sample_distance_of_first_input``: with VTK's default AutoAdjustSampleDistances the step
  is port 0's spacing, so a finer second volume is under-sampled (aliased) and the picture
  depends on the port order;
* ``test_headlight_of_inputs_off_the_union_origin``: VTK mixes coordinate spaces in the
  multi-volume headlight, so an input is lit from a wrong direction unless its volume matrix is
  the union box's (in practice: identity matrices and the union box starting at the world origin);
* ``test_lighting_comes_from_port_0``: the shade flag and material of port 0 apply to every input.

``test_two_volumes_match_vtk`` also checks that ``vtkMultiVolume.GetBounds()`` is the exact union
of the world boxes for an oblique second volume whose maximum corner alone sets a bound: VTK issue
19447 (that corner transformed without its translation) is fixed in the VTK tested here.

Metric (as in tests/test_vs_vtk.py): over the foreground (either alpha > 1/255), RGB over black,
in 1/255: ``mad`` mean absolute difference, ``p99`` its 99th percentile, ``bias`` the largest
|mean signed difference| of a channel, ``alpha`` mean absolute alpha difference.

Set ``VOXRAY_VTKCMP=1`` to print the metrics, ``VOXRAY_MV_IMAGES=docs/images`` to (re)write the
documentation images ``multivolume-vtk-*.png``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import voxray
from voxray.render import scene_bounds
from vtk_reference import vtk_available, vtk_render, vtk_render_multi

_OK, _WHY = vtk_available()
pytestmark = [pytest.mark.vtk, pytest.mark.skipif(not _OK, reason=_WHY)]

SIZE = (128, 128)
#: The smooth-volume limits of the single-volume comparison (LIMITS_SPHERE: 0.7 / 3 / 0.5, alpha
#: 0.3 for an opaque ball), alpha widened to 1.0 for translucent volumes (8-bit rounding of a
#: translucent alpha alone is 0.25). Measured (mad / p99 / bias / alpha), VTK 9.7.2 EGL/llvmpipe:
#: unshaded 0.32 / 0.98 / 0.24 / 0.46, shaded 0.27 / 0.81 / 0.12 / 0.45, high-opacity overlap
#: scene 0.40 / 1.29 / 0.38 / 0.56; the ball against VTK's single-volume mapper 0.44 / 1.51 / 0.10 / 0.03.
LIMITS_MV = dict(mad=0.8, p99=3.0, bias=0.6, alpha=1.0)


# ------------------------------------------------------------------------ helpers
def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [k for k in range(3) if k != axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _gaussian(n: int, spacing: float, sigma) -> np.ndarray:
    """A smooth anisotropic Gaussian blob, 1000 at the centre, about 30 at the faces."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64) * spacing
    c = (n - 1) / 2 * spacing
    r2 = ((x - c) / sigma[0]) ** 2 + ((y - c) / sigma[1]) ** 2 + ((z - c) / sigma[2]) ** 2
    return (1000 * np.exp(-0.5 * r2)).astype(np.float32)


def _ball(n: int, spacing: float, radius: float) -> np.ndarray:
    """1000 (1 - r / radius): a radial ramp whose iso-surfaces are spheres (exact gradients)."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32) * spacing
    c = (n - 1) / 2 * spacing
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)
    return np.clip(1000 * (1 - r / radius), 0, 1000).astype(np.float32)


def _camera(cam: dict) -> voxray.Camera:
    return voxray.Camera(position=cam["position"], focal_point=cam["focal_point"], view_up=cam["view_up"],
                         view_angle=cam["view_angle"], parallel_projection=cam["parallel_projection"],
                         parallel_scale=cam["parallel_scale"])


def _layer(spec: dict) -> voxray.Layer:
    """The voxray layer of a ``vtk_render_multi`` input: the same data, pose, TFs and lighting."""
    vol = voxray.Volume(spec["array"], spacing=spec.get("spacing", (1.0, 1.0, 1.0)),
                        origin=spec.get("origin", (0.0, 0.0, 0.0)))
    light = {k: spec[k] for k in ("ambient", "diffuse", "specular", "specular_power") if k in spec}
    return voxray.Layer(vol, color=voxray.ColorTF(spec["color_points"]), opacity=voxray.OpacityTF(spec["opacity_points"]),
                        shade=spec.get("shade", False), transform=spec.get("world_from_volume"),
                        interpolation=spec.get("interpolation", "linear"), **light)


def _metrics(rgb: np.ndarray, alpha: np.ndarray, ref: np.ndarray) -> dict:
    """mad, p99, bias, alpha of the module docstring; ``rgb`` over black, ``ref`` a VTK image."""
    b, b_alpha = ref[..., :3].astype(np.float64), ref[..., 3].astype(np.float64)
    a, a_alpha = rgb.astype(np.float64), np.clip(alpha.astype(np.float64), 0.0, 1.0)
    fg = (a_alpha > 1.0 / 255) | (b_alpha > 1.0 / 255)
    assert fg.sum() > 300, f"only {fg.sum()} foreground pixels: the scene does not show"
    d = (a - b)[fg]
    return dict(mad=float(np.abs(d).mean() * 255), p99=float(np.percentile(np.abs(d), 99) * 255),
                bias=float(np.abs(d.mean(axis=0)).max() * 255), alpha=float(np.abs(a_alpha - b_alpha)[fg].mean() * 255))


def _vx_metrics(img: voxray.Image, ref: np.ndarray) -> dict:
    return _metrics(img.to_float()[..., :3], img.premultiplied[..., 3], ref)


def _failures(m: dict, limits: dict) -> list:
    return [f"{k}={m[k]:.3g} > {lim}" for k, lim in limits.items() if m[k] > lim]


def _report(name: str, values: dict) -> None:
    if os.environ.get("VOXRAY_VTKCMP"):
        print(f"\n[vtk-multivolume] {name}: " + ", ".join(f"{k}={v:.4g}" for k, v in values.items()))


def _save(name: str, panels: list) -> None:
    """Writes ``docs/images/multivolume-vtk-<name>.png`` (panels side by side, each labelled)
    when VOXRAY_MV_IMAGES names the folder."""
    folder = os.environ.get("VOXRAY_MV_IMAGES")
    if not folder:
        return
    from PIL import Image as PILImage
    from PIL import ImageDraw

    tiles = []
    for label, rgb in panels:
        tile = PILImage.fromarray(np.round(np.clip(rgb[..., :3], 0, 1) * 255).astype(np.uint8))
        ImageDraw.Draw(tile).text((3, 2), label, fill=(255, 255, 0))
        tiles.append(tile)
    row = PILImage.new("RGB", (sum(t.width for t in tiles) + 2 * (len(tiles) - 1), tiles[0].height), (80, 80, 80))
    x = 0
    for t in tiles:
        row.paste(t, (x, 0))
        x += t.width + 2
    Path(folder).mkdir(parents=True, exist_ok=True)
    row.save(Path(folder) / f"multivolume-vtk-{name}.png")


def _diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.clip(np.abs(a[..., :3] - b[..., :3]) * 8.0, 0.0, 1.0)


# ------------------------------------------------------------------------ the comparison scene
# A: 48^3 at spacing 1 at the origin (warm colours); B: 40^3 at spacing 0.8 (cool colours), turned
# 30 deg about z, 20 about y, -15 about x by its user matrix and moved so that its centre is at
# (30, 26, 24): it overlaps A's blob and sticks out of A's box on x, y and z.
A_ARRAY = _gaussian(48, 1.0, (9.0, 8.0, 7.0))
B_ARRAY = _gaussian(40, 0.8, (5.0, 7.0, 6.0))
B_CENTRE_INDEX = np.full(3, 19.5 * 0.8)
B_ROTATION = _rot(2, 30) @ _rot(1, 20) @ _rot(0, -15)
B_POSE = np.eye(4)
B_POSE[:3, :3] = B_ROTATION
B_POSE[:3, 3] = np.array([30.0, 26.0, 24.0]) - B_ROTATION @ B_CENTRE_INDEX
A_COLOR = [(0, 1.0, 0.3, 0.1), (1000, 1.0, 0.8, 0.3)]
B_COLOR = [(0, 0.1, 0.5, 1.0), (1000, 0.3, 1.0, 0.6)]


def _opacity(top: float) -> list:
    return [(0, 0.0), (150, 0.0), (1000, top)]


def _scene(*, top: float, shade: bool, b_placement: str) -> list:
    """[A, B] as vtk_render_multi inputs; B placed by its rotating user matrix or by its origin."""
    a = dict(array=A_ARRAY, color_points=A_COLOR, opacity_points=_opacity(top), shade=shade)
    b = dict(array=B_ARRAY, spacing=(0.8, 0.8, 0.8), color_points=B_COLOR, opacity_points=_opacity(top), shade=shade)
    if b_placement == "pose":
        b["world_from_volume"] = B_POSE
    else:
        b["origin"] = (14.0, 12.0, 10.0)
    return [a, b]


def _union_of_world_boxes(specs: list) -> np.ndarray:
    """The exact union of the inputs' world point boxes, from all 8 corners of each."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for s in specs:
        n = np.array(s["array"].shape[::-1]) - 1
        size = n * np.asarray(s.get("spacing", (1.0, 1.0, 1.0)))
        corners = np.array([[x, y, z, 1.0] for x in (0, size[0]) for y in (0, size[1]) for z in (0, size[2])])
        corners[:, :3] += np.asarray(s.get("origin", (0.0, 0.0, 0.0)))
        world = corners @ np.asarray(s.get("world_from_volume", np.eye(4))).T
        lo, hi = np.minimum(lo, world[:, :3].min(0)), np.maximum(hi, world[:, :3].max(0))
    return np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])


# ------------------------------------------------------------------------ where VTK is right
@pytest.mark.parametrize("shade,b_placement", [(False, "pose"), (True, "origin")], ids=["unshaded-rotated", "shaded"])
def test_two_volumes_match_vtk(shade, b_placement):
    """Two overlapping smooth volumes, composite, linear, interpolate-first; LIMITS_MV.

    Unshaded, B has the oblique rotation + translation user matrix. Shaded, B is placed by its
    origin instead: VTK's multi-volume headlight is only right when every volume matrix is the
    union box's (here: identity, union box from the origin), see
    test_headlight_of_inputs_off_the_union_origin. The sample distance is explicit on both (0.4,
    half of B's spacing); VTK's camera is handed to voxray and must be voxray's own default
    camera for the union bounds; VTK's union bounds must be the exact union of the world boxes.
    """
    specs = _scene(top=0.4, shade=shade, b_placement=b_placement)
    ref = vtk_render_multi(specs, sample_distance=0.4, azimuth=30, elevation=20, zoom=1.7, size=SIZE)
    layers = [_layer(s) for s in specs]

    exact = _union_of_world_boxes(specs)
    np.testing.assert_allclose(ref["bounds"], exact, atol=1e-6,
                               err_msg="vtkMultiVolume.GetBounds() is not the union of the inputs' world boxes")
    np.testing.assert_allclose(scene_bounds(layers), exact, atol=1e-9)
    if b_placement == "pose":
        # The VTK 19447 case: B's maximum corner alone sets the union's y maximum (row y of the
        # rotation is positive), and that bound lies outside A's box.
        size = 39 * 0.8
        corners = np.array([[x, y, z, 1.0] for x in (0, size) for y in (0, size) for z in (0, size)]) @ B_POSE.T
        assert corners[-1, 1] == pytest.approx(exact[3]) and corners[:-1, 1].max() < exact[3] - 1.0 and exact[3] > 47.0
    mine = voxray.Camera.looking_at(scene_bounds(layers), aspect=SIZE[0] / SIZE[1], azimuth=30, elevation=20, zoom=1.7)
    for key in ("position", "focal_point", "view_up"):
        np.testing.assert_allclose(getattr(mine, key), ref["camera"][key], rtol=1e-6, atol=1e-6)

    img = voxray.render(layers, overlap="over", camera=_camera(ref["camera"]), size=SIZE, sample_distance=0.4)
    m = _vx_metrics(img, ref["image"])
    name = "shaded" if shade else "unshaded"
    _report(name, m)
    _save(f"composite-{name}", [("voxray", img.to_float()), ("VTK multi", ref["image"]),
                                ("8x diff", _diff(img.to_float(), ref["image"]))])
    bad = _failures(m, LIMITS_MV)
    assert not bad, f"{name}: voxray differs from vtkMultiVolume: {bad}; all {m}"


def test_vtk_composites_inputs_over_in_port_order():
    """VTK's rule for samples of several inputs at one step is voxray's ``overlap="over"`` in
    port order: it depends on the input order.

    High opacity (0.9 per unit) and a long step (1.0, explicit on both) make the overlap rules far
    apart. For both port orders, voxray ``over`` with the layers in port order is within LIMITS_MV
    of VTK, while ``mix`` (order-free) and ``over`` in the other order are at least 4x the mad
    limit away; the two VTK pictures differ from each other as much. The generated shader is
    checked too: one front-to-back ``over`` per input inside the step loop.
    """
    a, b = _scene(top=0.9, shade=False, b_placement="pose")
    results = {}
    for order, specs in (("AB", [a, b]), ("BA", [b, a])):
        ref = vtk_render_multi(specs, sample_distance=1.0, azimuth=30, elevation=20, zoom=1.7, size=SIZE)
        cam = _camera(ref["camera"])
        layers = [_layer(s) for s in specs]
        same = voxray.render(layers, overlap="over", camera=cam, size=SIZE, sample_distance=1.0)
        mix = voxray.render(layers, overlap="mix", camera=cam, size=SIZE, sample_distance=1.0)
        other = voxray.render(layers[::-1], overlap="over", camera=cam, size=SIZE, sample_distance=1.0)
        m_same, m_mix, m_other = (_vx_metrics(i, ref["image"]) for i in (same, mix, other))
        for rule, m in (("over, port order", m_same), ("mix", m_mix), ("over, reversed", m_other)):
            _report(f"VTK {order} vs voxray {rule}", m)
        assert not _failures(m_same, LIMITS_MV), f"VTK {order} vs voxray over in port order: {m_same}"
        for rule, m in (("mix", m_mix), ("over reversed", m_other)):
            assert m["mad"] > 4 * LIMITS_MV["mad"], f"VTK {order} is as close to voxray {rule} ({m}): the rules do not separate"
        results[order] = (ref, same, mix)
        shader = ref["fragment_shader"]
        if shader is not None:
            loop = shader[shader.index("vec4 castRay("):]
            assert loop.count("g_fragColor = (1.0f - g_fragColor.a) * g_srcColor + g_fragColor;") == 2, \
                "VTK's multi-volume step no longer composites each input front to back; re-check the overlap rule"
    swap = _metrics(results["BA"][0]["image"][..., :3], results["BA"][0]["image"][..., 3], results["AB"][0]["image"])
    _report("VTK AB vs VTK BA", swap)
    assert swap["mad"] > 4 * LIMITS_MV["mad"], f"VTK's picture does not depend on the port order: {swap}"
    ref, same, mix = results["AB"]
    _save("overlap-rule", [("VTK A,B", ref["image"]), ("voxray over", same.to_float()), ("voxray mix", mix.to_float()),
                           ("VTK B,A", results["BA"][0]["image"]), ("8x over-VTK", _diff(same.to_float(), ref["image"])),
                           ("8x mix-VTK", _diff(mix.to_float(), ref["image"]))])


# ------------------------------------------------------------------------ where VTK is wrong
WHITE = [(0, 1.0, 1.0, 1.0), (1000, 1.0, 1.0, 1.0)]
CLEAR = [(0, 0.0), (1000, 0.0)]


def _clear_first_input(n: int = 32, **extra) -> dict:
    """A transparent first input: it only sets the union box, the step and port 0's property."""
    arr = np.zeros((n, n, n), np.float32)
    arr[0, 0, 0] = 1000  # a non-empty data range
    return dict(array=arr, color_points=WHITE, opacity_points=CLEAR, **extra)


def test_half_voxel_beyond_point_bounds():
    """VTK samples every input of a vtkMultiVolume half a voxel beyond its point bounds.

    B is a constant 9^3 cube (spacing 1, 8 units wide) inside a transparent first input's box,
    seen face-on in parallel projection at 4 pixels per unit. Its point bounds are 8 units = 32
    pixels wide; voxray draws exactly that, and so does VTK's single-volume mapper (rays only
    between the first and last texel centres), but in the multi-volume shader an input is sampled
    wherever its texture coordinate is in [0, 1], i.e. up to the texture edge, half a voxel beyond
    the last point, with the edge value (clamp to edge): 9 units = 36 pixels.
    """
    cube = np.full((9, 9, 9), 1000, np.float32)
    half = [(0, 0.5), (1000, 0.5)]
    origin = (11.5, 11.5, 11.5)
    cam = dict(position=(15.5, 15.5, 200.0), focal_point=(15.5, 15.5, 15.5), view_up=(0, 1, 0), view_angle=30.0,
               parallel_projection=True, parallel_scale=16.0)
    b = dict(array=cube, origin=origin, color_points=WHITE, opacity_points=half)
    multi = vtk_render_multi([_clear_first_input(), b], sample_distance=0.25, camera=cam, size=SIZE)["image"]
    single = vtk_render(cube, origin=origin, color_points=WHITE, opacity_points=half, sample_distance=0.25,
                        camera=cam, size=SIZE)["image"]
    img = voxray.render([_layer(_clear_first_input()), _layer(b)], camera=_camera(cam),
                        size=SIZE, sample_distance=0.25)

    def width(alpha):
        return int((alpha[64] > 0.05).sum()), int((alpha[:, 64] > 0.05).sum())

    widths = dict(voxray=width(img.premultiplied[..., 3]), vtk_single=width(single[..., 3]), vtk_multi=width(multi[..., 3]))
    _report("half voxel (pixels wide, high)", {k: float(v[0]) for k, v in widths.items()})
    _save("half-voxel", [("voxray", img.to_float()), ("VTK single", single), ("VTK multi", multi),
                         ("8x multi-voxray", _diff(multi, img.to_float()))])
    assert widths["voxray"] == (32, 32), f"voxray's cube is not its 8-unit point bounds wide: {widths}"
    assert widths["vtk_single"] == (32, 32), f"VTK's single-volume mapper changed: {widths}"
    assert widths["vtk_multi"] == (36, 36), f"vtkMultiVolume no longer pads inputs by half a voxel: {widths}; update the docs"


def _stripes(nz: int = 41, nxy: int = 24) -> np.ndarray:
    """A triangle wave along z with a period of 4 voxels: 1000, 500, 0, 500, 1000, ..."""
    profile = np.array([1000, 500, 0, 500], np.float32)[np.arange(nz) % 4]
    return np.ascontiguousarray(np.broadcast_to(profile[:, None, None], (nz, nxy, nxy)))


def test_sample_distance_of_first_input():
    """With VTK's default AutoAdjustSampleDistances a vtkMultiVolume steps by port 0's spacing.

    Port 0: a transparent 16^3 volume at spacing 1 (step 1). B: stripes along z with a period of
    1 world unit (a triangle wave over 4 voxels of 0.25), 10 units deep, opacity 0.3 per unit at
    the peaks, seen straight down -z in parallel projection. Exact (trilinear field, continuous
    integral): alpha = 1 - exp(10 (-1 - 0.7 ln 0.7 / 0.3)) = 0.813. voxray's default step is the
    finest spacing of any layer (0.25) and gives that within 2/255. VTK steps by 1.0 = one
    period, so every sample of a ray sees the same phase of the stripes: with B's grid a whole
    number of steps below the union box's top (port 0's top face), all 11 samples land on the
    peaks (alpha 1 - 0.7^11 = 0.980); moved by half a period, all land in the troughs and B
    vanishes (alpha 0). With the ports swapped (B
    first) VTK steps by 0.25 and is close to the exact value (it reads 10.25 units of B, half a
    voxel beyond each face, so slightly more opaque).
    """
    a_max = 0.3
    exact = 1 - np.exp(10 * (-1 - (1 - a_max) * np.log(1 - a_max) / a_max))
    first = _clear_first_input(16)
    cam = dict(position=(7.5, 7.5, 200.0), focal_point=(7.5, 7.5, 7.5), view_up=(0, 1, 0), view_angle=30.0,
               parallel_projection=True, parallel_scale=8.0)
    centre = (SIZE[1] // 2, SIZE[0] // 2)
    values = {}
    for phase, z0 in (("peaks", 2.0), ("troughs", 2.5)):
        b = dict(array=_stripes(), spacing=(0.25, 0.25, 0.25), origin=(4.0, 4.0, z0), color_points=WHITE,
                 opacity_points=[(0, 0.0), (1000, a_max)])
        coarse = vtk_render_multi([first, b], camera=cam, size=SIZE)
        fine = vtk_render_multi([b, first], camera=cam, size=SIZE)
        assert coarse["sample_distance"] == 1.0 and fine["sample_distance"] == 0.25
        img = voxray.render([_layer(first), _layer(b)], camera=_camera(cam), size=SIZE)
        values[phase] = dict(exact=exact, voxray=float(img.premultiplied[centre][3]),
                             vtk_port0_coarse=float(coarse["image"][centre][3]), vtk_port0_fine=float(fine["image"][centre][3]))
        _report(f"stripes, VTK samples on the {phase}", values[phase])
        assert values[phase]["voxray"] == pytest.approx(exact, abs=2 / 255), f"{phase}: voxray {values[phase]}"
        assert values[phase]["vtk_port0_fine"] == pytest.approx(exact, abs=0.03), f"{phase}: VTK, B first: {values[phase]}"
    assert values["peaks"]["vtk_port0_coarse"] == pytest.approx(1 - (1 - a_max) ** 11, abs=2 / 255), values
    assert values["troughs"]["vtk_port0_coarse"] < 2 / 255, values

    # Seen in perspective from close above (60-degree view angle), the rays tilt by up to ~20
    # degrees, the phase of VTK's samples drifts along each ray by a different amount and the
    # aliasing shows as a bright disc and moire rings; voxray's image of the (wider) stripes
    # stays flat.
    b = dict(array=_stripes(nxy=64), spacing=(0.25, 0.25, 0.25), origin=(-0.375, -0.375, 2.0), color_points=WHITE,
             opacity_points=[(0, 0.0), (1000, a_max)])
    view = dict(position=(7.5, 7.5, 30.0), focal_point=(7.5, 7.5, 7.0), view_up=(0.0, 1.0, 0.0), view_angle=60.0)
    coarse = vtk_render_multi([first, b], camera=view, size=SIZE)["image"]
    fine = vtk_render_multi([b, first], camera=view, size=SIZE)["image"]
    img = voxray.render([_layer(first), _layer(b)], camera=_camera(dict(view, parallel_projection=False, parallel_scale=1.0)),
                        size=SIZE)
    inner = np.s_[40:88, 40:88]  # rays that leave B through its bottom face (about +-31 pixels)
    spread = dict(voxray=float(img.premultiplied[inner][..., 3].std() * 255),
                  vtk_coarse_first=float(coarse[inner][..., 3].std() * 255),
                  vtk_fine_first=float(fine[inner][..., 3].std() * 255))
    _report("stripes in perspective: std of alpha over the centre (1/255)", spread)
    _save("sample-distance", [("voxray", img.to_float()), ("VTK, coarse first", coarse), ("VTK, fine first", fine)])
    assert spread["voxray"] < 3.0 and spread["vtk_coarse_first"] > 8.0, spread


def _centroid_of_highlight(rgb: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Intensity-weighted centre (x, y) of the brightest 5 % of the opaque pixels."""
    g = rgb[..., 0]
    top = np.percentile(g[alpha > 0.5], 95)
    yy, xx = np.nonzero((g >= top) & (alpha > 0.5))
    w = g[yy, xx]
    return np.array([(xx * w).sum() / w.sum(), (yy * w).sum() / w.sum()])


@pytest.mark.parametrize("placement", ["rotated", "shifted"])
def test_headlight_of_inputs_off_the_union_origin(placement):
    """VTK's multi-volume headlight is computed from mixed coordinate spaces.

    The shader sets, per input i, ``g_ldir[i] = normalize(in_eyePosObjs[i+1] - ip_vertexPos)``:
    the eye in input i's data coordinates minus the ray's entry point in the *union box's*
    coordinates (world minus the union's min corner). That is the right direction only when
    input i's volume matrix is the union box's translation. Scene: a diffuse-only, opaque white
    ball (iso-sphere of radius 9.8) as port 1 behind a transparent port 0, seen in perspective
    from 60 units straight at its centre. A headlight puts the highlight at the point facing the
    camera, i.e. at the image centre, by symmetry. "rotated": the ball has a rotation +
    translation user matrix; "shifted": both volumes have identity matrices but sit away from the
    world origin (the union box starts at (20, 10, 5)). voxray and VTK's single-volume mapper put
    the highlight at the centre within half a pixel and agree to LIMITS_MV; VTK's multi-volume
    highlight is many pixels off.
    """
    n, sp = 40, 0.8
    c = (n - 1) / 2 * sp
    light = dict(ambient=0.0, diffuse=1.0, specular=0.0, shade=True)
    ball = dict(array=_ball(n, sp, 14.0), spacing=(sp, sp, sp), color_points=WHITE,
                opacity_points=[(0, 0.0), (300, 0.0), (301, 1.0), (1000, 1.0)], **light)
    first = _clear_first_input(48, **light)
    if placement == "rotated":
        centre = np.array([34.0, 20.0, 16.0])
        axis = np.array([1.0, 1.0, 0.3]) / np.linalg.norm([1.0, 1.0, 0.3])
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rotation = np.eye(3) + np.sin(np.radians(60)) * k + (1 - np.cos(np.radians(60))) * k @ k
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation, centre - rotation @ np.full(3, c)
        ball["world_from_volume"] = pose
    else:
        ball["origin"] = first["origin"] = (20.0, 10.0, 5.0)
        centre = np.array(ball["origin"]) + c
    cam = dict(position=tuple(centre + (0.0, 0.0, 60.0)), focal_point=tuple(centre), view_up=(0, 1, 0), view_angle=30.0)
    multi = vtk_render_multi([first, ball], sample_distance=0.1, camera=cam, size=SIZE)
    single = vtk_render(ball["array"], spacing=ball["spacing"], origin=ball.get("origin", (0, 0, 0)),
                        world_from_volume=ball.get("world_from_volume"), color_points=WHITE,
                        opacity_points=ball["opacity_points"], sample_distance=0.1, camera=cam, size=SIZE,
                        **light)["image"]
    img = voxray.render([_layer(first), _layer(ball)], camera=_camera(multi["camera"]), size=SIZE, sample_distance=0.1)
    expected = np.array([(SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2])
    off = {name: float(np.linalg.norm(_centroid_of_highlight(rgb[..., :3], alpha) - expected))
           for name, rgb, alpha in (("voxray", img.to_float(), img.premultiplied[..., 3]),
                                    ("vtk_single", single, single[..., 3]),
                                    ("vtk_multi", multi["image"], multi["image"][..., 3]))}
    m = _vx_metrics(img, single)
    _report(f"headlight {placement}: highlight off the centre (pixels)", off)
    _report(f"headlight {placement}: voxray vs VTK single volume", m)
    _save(f"headlight-{placement}", [("voxray", img.to_float()), ("VTK single", single), ("VTK multi", multi["image"])])
    assert off["voxray"] < 0.5 and off["vtk_single"] < 0.5, f"the highlight is off the centre: {off}"
    assert not _failures(m, LIMITS_MV), f"voxray vs VTK's single-volume mapper: {m}"
    assert off["vtk_multi"] > 3.0, f"vtkMultiVolume's headlight is right now ({off}); update the docs"


def test_lighting_comes_from_port_0():
    """VTK shades every input of a vtkMultiVolume with port 0's shade flag and material.

    Two identical diffuse-lit balls side by side (identity matrices, union box from the origin,
    where VTK's headlight is right): port 0 unshaded, port 1 shaded. voxray shades each layer by
    its own property: its port-1 ball equals VTK's single-volume shaded render of it. VTK draws
    both balls flat, and with the flags swapped both shaded.
    """
    n, sp = 40, 0.8
    light = dict(ambient=0.0, diffuse=1.0, specular=0.0)
    step = [(0, 0.0), (300, 0.0), (301, 1.0), (1000, 1.0)]
    left = dict(array=_ball(n, sp, 14.0), spacing=(sp, sp, sp), color_points=WHITE, opacity_points=step, **light)
    right = dict(left, origin=(34.0, 0.0, 0.0))
    cam = dict(position=(32.6, 15.6, 150.0), focal_point=(32.6, 15.6, 15.6), view_up=(0, 1, 0), view_angle=30.0)
    half = np.s_[:, SIZE[0] // 2:]  # the right-hand ball
    shaded_alone = vtk_render(right["array"], spacing=right["spacing"], origin=right["origin"], color_points=WHITE,
                              opacity_points=step, shade=True, sample_distance=0.1, camera=cam, size=SIZE, **light)["image"]
    flat_alone = vtk_render(right["array"], spacing=right["spacing"], origin=right["origin"], color_points=WHITE,
                            opacity_points=step, shade=False, sample_distance=0.1, camera=cam, size=SIZE)["image"]
    out = {}
    for flags in ((False, True), (True, False)):
        specs = [dict(left, shade=flags[0]), dict(right, shade=flags[1])]
        ref = vtk_render_multi(specs, sample_distance=0.1, camera=cam, size=SIZE)["image"]
        img = voxray.render([_layer(s) for s in specs], camera=_camera(dict(cam, parallel_projection=False, parallel_scale=1.0)),
                            size=SIZE, sample_distance=0.1)
        want = (shaded_alone if flags[1] else flat_alone)[half]
        ball = want[..., 3] > 0.5
        d_vx = float(np.abs(img.to_float()[half][..., :3] - want[..., :3])[ball].mean() * 255)
        d_vtk = float(np.abs(ref[half][..., :3] - want[..., :3])[ball].mean() * 255)
        out[flags] = (ref, img)
        _report(f"port shade flags {flags}: right ball vs its own single render", dict(voxray=d_vx, vtk_multi=d_vtk))
        assert d_vx < 1.0, f"voxray's port-1 ball is not lit by its own property {flags}: {d_vx}"
        assert d_vtk > 20.0, f"vtkMultiVolume lights port 1 by its own property now {flags}: {d_vtk}; update the docs"
    ref, img = out[(False, True)]
    _save("port0-lighting", [("voxray", img.to_float()), ("VTK multi", ref)])
