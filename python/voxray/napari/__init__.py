"""voxray in napari: a reader, label tables as napari label colormaps, and a render dock widget.

The plugin is declared in ``napari.yaml`` (npe2) and installed with ``pip install 'voxray[napari]'``:
``File > Open`` reads the formats :func:`voxray.read` reads, placed in napari's world with the file's
spacing, origin and direction, and an integer volume with a colour table beside it (``seg.nii.gz`` and
``seg.txt``, ``seg.ctbl``, ``seg.csv``, ``seg_labels.txt`` or ``seg_labels.csv``) opens as a Labels
layer in the table's colours. ``Plugins > Render with voxray`` renders the visible 3D layers with
voxray (smooth labels, presets, shading) into an image layer or a file.

napari itself is imported only by the functions that need it.
"""

from ._convert import from_napari_colormap, layer_data, to_napari_colormap, volume_from_layer
from ._reader import get_reader, read
from ._widget import render_layers

__all__ = ["from_napari_colormap", "get_reader", "layer_data", "read", "render_layers", "to_napari_colormap",
           "volume_from_layer"]
