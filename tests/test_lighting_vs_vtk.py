"""``lighting="shadows"`` beside VTK's volumetric shadows (vtkGPUVolumeRayCastMapper, VTK >= 9.2,
``SetVolumetricScatteringBlending``), on a tiny scene: a radially smooth ball lit from +x by one
directional scene light, seen along -z (VTK's reset camera), so the lit side is the right half of
the image and the far side the left half.

Two-sided gradient shading alone lights both halves alike (|n.l| is symmetric about the light's
plane): VTK with blending 0 and voxray's headlight give a far/lit luminance ratio of 1. With
shadows the far side is behind the ball's own matter. Measured (VTK 9.7.2 on EGL/llvmpipe):
far/lit 0.13 for VTK (blending 1, reach 1) and 0.30 for voxray; voxray's unshadowed ambient term
(0.1 here) keeps its far side brighter. The test asks for each ratio below 0.5 and the two within
a factor of 3 of each other (docs/lighting.md has the mapping of the two models).
"""

from __future__ import annotations

import numpy as np
import pytest

import voxray
from vtk_reference import vtk_available, vtk_render

_OK, _WHY = vtk_available()
pytestmark = [pytest.mark.vtk, pytest.mark.skipif(not _OK, reason=_WHY)]

TRAVEL = (-1.0, 0.0, 0.0)  # the light's direction of travel: it comes from +x
COLOR = [(0.0, 1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0)]
OPACITY = [(0.0, 0.0), (0.05, 0.0), (0.3, 0.6), (1.0, 0.6)]
SHADING = dict(shade=True, ambient=0.1, diffuse=0.9, specular=0.0)


def _ball(n: int = 32) -> np.ndarray:
    z, y, x = np.mgrid[-1:1:n * 1j, -1:1:n * 1j, -1:1:n * 1j]
    return np.clip(1 - np.sqrt(x**2 + y**2 + z**2), 0, 1).astype(np.float32)


def far_over_lit(rgba: np.ndarray) -> float:
    """Mean luminance of the ball's left (far from the light) half over its right (lit) half."""
    rgba = np.asarray(rgba, float)
    covered = rgba[..., 3] > 0.2
    lum = rgba[..., :3].mean(axis=-1)
    left = np.zeros(covered.shape, bool)
    left[:, : covered.shape[1] // 2] = True
    return float(lum[covered & left].mean() / lum[covered & ~left].mean())


def test_shadowed_ball_is_dark_on_the_far_side_in_vtk_and_in_voxray():
    ball = _ball()
    common = dict(color_points=COLOR, opacity_points=OPACITY, size=(48, 48), sample_distance=0.5,
                  lights=[{"direction": TRAVEL}], global_illumination_reach=1.0, **SHADING)
    vtk_plain = far_over_lit(vtk_render(ball, volumetric_scattering_blending=0.0, **common)["image"])
    vtk_shadow = far_over_lit(vtk_render(ball, volumetric_scattering_blending=1.0, **common)["image"])
    vol = voxray.Volume(ball)
    ours = dict(color=COLOR, opacity=OPACITY, size=(48, 48), sample_distance=0.5, background=None,
                lights=[voxray.Light.directional(TRAVEL)], **SHADING)
    vox_plain = far_over_lit(voxray.render(vol, lighting="headlight", **ours).premultiplied)
    vox_shadow = far_over_lit(voxray.render(vol, lighting="shadows", **ours).premultiplied)
    # Without shadows both halves are lit alike: the darkening below is the shadows'.
    assert vtk_plain == pytest.approx(1.0, abs=0.05) and vox_plain == pytest.approx(1.0, abs=0.05)
    assert vtk_shadow < 0.5 and vox_shadow < 0.5, (vtk_shadow, vox_shadow)
    assert 1 / 3 < vox_shadow / vtk_shadow < 3, (vtk_shadow, vox_shadow)
