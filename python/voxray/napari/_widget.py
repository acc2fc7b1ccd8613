"""The dock widget: renders napari's visible 3D layers with voxray, into an image layer or a file."""

from __future__ import annotations

from typing import Any, Iterable, List, Optional, Tuple

from .. import _colormaps
from ..errors import VoxrayError
from ..image import Image
from ..layer import Layer
from ..presets import PRESETS
from ..render import render
from ._convert import layers_to_render, volume_from_layer

#: The image layer the widget renders into (replaced on each render).
OUTPUT_LAYER = "voxray render"


def _image_keywords(volume: Any, layer: Any, preset: Optional[str], shade: bool) -> dict:
    if preset is not None:
        p = PRESETS[preset]
        return p.render_kwargs(range=volume.range if p.units == "normalized" else None)
    name = getattr(layer.colormap, "name", "gray")
    try:
        _colormaps.table(name)
    except VoxrayError:
        name = "gray"  # a napari-only colormap: voxray draws it grey rather than fail
    return {"cmap": name, "range": tuple(float(c) for c in layer.contrast_limits), "shade": shade}


def render_layers(layers: Iterable[Any], *, preset: Optional[str] = None, smooth_labels: bool = True,
                  shade: bool = True, size: Tuple[int, int] = (512, 512), azimuth: float = 0.0,
                  elevation: float = 0.0, backend: str = "auto") -> Image:
    """Renders napari layers with voxray, each where napari places it.

    Parameters
    ----------
    layers : iterable of napari layers
        The visible 3D Image and Labels layers among them are drawn (``viewer.layers`` for all).
    preset : str, optional
        A :data:`voxray.PRESETS` name for the Image layers; default their napari colormap (when voxray
        knows its name, else grey) over their contrast limits.
    smooth_labels : bool
        Labels layers with ``interpolation="smooth"`` (smooth, shaded boundaries); else classify-first.
    shade : bool
        Phong shading (a preset brings its own).
    size, azimuth, elevation, backend
        As for :func:`voxray.render`.

    Returns
    -------
    voxray.Image

    Examples
    --------
    >>> import numpy as np, napari
    >>> from voxray.napari import render_layers
    >>> ball = np.fromfunction(lambda z, y, x: 100.0 * ((z - 8) ** 2 + (y - 8) ** 2 + (x - 8) ** 2 < 36), (17, 17, 17))
    >>> layers = [napari.layers.Image(ball.astype(np.float32), colormap="viridis", contrast_limits=(0, 100))]
    >>> np.asarray(render_layers(layers, size=(32, 32), backend="cpu")).shape
    (32, 32, 4)
    """
    if preset is not None and preset not in PRESETS:
        raise VoxrayError(f"preset {preset!r} is not one of {', '.join(PRESETS)}")
    drawn: List[Layer] = []
    for layer in layers_to_render(layers):
        volume, table = volume_from_layer(layer)
        if table is not None:
            drawn.append(Layer(volume, labels=table, shade=shade, interpolation="smooth" if smooth_labels else "linear"))
        else:
            drawn.append(Layer(volume, **_image_keywords(volume, layer, preset, shade)))
    if not drawn:
        raise VoxrayError("no visible 3D Image or Labels layer to render")
    return render(drawn, size=size, azimuth=azimuth, elevation=elevation, backend=backend)


def show_render(viewer: Any, image: Image) -> Any:
    """Puts a render into the viewer's ``"voxray render"`` RGBA layer (made, or its data replaced)."""
    import numpy as np

    rgba = np.asarray(image)
    if OUTPUT_LAYER in viewer.layers:
        out = viewer.layers[OUTPUT_LAYER]
        out.data = rgba
        return out
    return viewer.add_image(rgba, name=OUTPUT_LAYER, rgb=True)
