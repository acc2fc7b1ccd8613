"""The 17 drawing keywords are declared once (voxray.layer.DRAWING_KEYWORDS) and shared by
voxray.render and voxray.Layer: both signatures list every one as keyword-only with its default,
both help texts document every one, and both draw the same."""

from __future__ import annotations

import inspect
import pydoc

import numpy as np
import pytest

import voxray
from voxray.layer import DRAWING_KEYWORDS

NAMES = [k.name for k in DRAWING_KEYWORDS]


def test_seventeen_keywords_declared_once():
    assert NAMES == ["labels", "cmap", "range", "color", "opacity", "gradient_opacity", "blend", "iso",
                     "interpolation", "classify_first", "shade", "ambient", "diffuse", "specular",
                     "specular_power", "opacity_unit_distance", "crop"]
    assert len(set(NAMES)) == 17


@pytest.mark.parametrize("target", [voxray.render, voxray.Layer], ids=["render", "Layer"])
def test_signature_lists_every_keyword_keyword_only(target):
    params = inspect.signature(target).parameters
    assert list(params)[0] == "volume" and params["volume"].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD
    assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    for k in DRAWING_KEYWORDS:
        p = params[k.name]
        assert p.kind is inspect.Parameter.KEYWORD_ONLY, k.name
        assert p.default == k.default and p.annotation == k.annotation, k.name
    assert params["shade"].default is False and params["ambient"].default == 0.1
    assert params["blend"].default == "composite" and params["specular_power"].default == 10.0


@pytest.mark.parametrize("target", [voxray.render, voxray.Layer], ids=["render", "Layer"])
def test_help_documents_every_keyword(target):
    text = pydoc.render_doc(target, renderer=pydoc.plaintext)
    assert "<drawing keywords>" not in text
    for k in DRAWING_KEYWORDS:
        assert f"{k.name} : {k.kind}" in text, k.name
        assert k.doc.split()[0] in text, k.name
    assert "Phong specular exponent (VTK's default 10)." in text


def test_unknown_keyword_is_a_type_error():
    vol = voxray.Volume(np.zeros((4, 4, 4), np.float32))
    with pytest.raises(TypeError, match="unexpected keyword argument 'shading'"):
        voxray.render(vol, shading=True)
    with pytest.raises(TypeError, match="unexpected keyword argument 'shading'"):
        voxray.Layer(vol, shading=True)
    with pytest.raises(TypeError):
        voxray.Layer(vol, None)  # labels is keyword-only


def test_render_and_layer_draw_the_same():
    z, y, x = np.mgrid[:16, :16, :16]
    vol = voxray.Volume(np.exp(-((x - 8.0) ** 2 + (y - 7.0) ** 2 + (z - 8.5) ** 2) / 20.0).astype(np.float32))
    kwargs = dict(cmap="magma", range=(0.0, 1.0), shade=True, specular=0.5, crop=((1, 15), (0, 16), (2, 14)),
                  opacity_unit_distance=2.0)
    a = voxray.render(vol, size=(24, 20), azimuth=30, **kwargs)
    b = voxray.render(voxray.Layer(vol, **kwargs), size=(24, 20), azimuth=30)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.asarray(a)[..., :3].max() > 50
    # a keyword changes the image: the defaults are really passed through
    c = voxray.render(vol, size=(24, 20), azimuth=30, **{**kwargs, "shade": False})
    assert not np.array_equal(np.asarray(a), np.asarray(c))
