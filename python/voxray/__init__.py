"""voxray: volume rendering of 3D images with a Rust core.

Headless (no GPU, no OpenGL), numpy in and out, VTK's transfer-function and camera semantics.

Examples
--------
>>> import voxray
>>> vol = voxray.read("examples/data/frogtissue.mhd")
>>> labels = voxray.LabelTable.from_colorfile("examples/data/colorfile.txt", opacity=0.25)
>>> img = voxray.render(vol, labels=labels, size=(64, 64), azimuth=30, elevation=20)
>>> import os, tempfile
>>> img.save(os.path.join(tempfile.mkdtemp(), "frog.png"))
"""

from ._core import __version__
from ._engine import CancelToken
from .auto import auto_transfer
from .batch import batch
from .camera import Camera
from .errors import ColorFileError, ImageReadError, RenderCancelled, VoxrayError, VoxrayWarning
from .export import MeshReport, export_mesh, export_points
from .image import Image
from .layer import Layer, Mask
from .lighting import Light
from .multiscale import Multiscale, open
from .presets import PRESETS, Preset, preset
from .render import BLEND_MODES, render
from .scene import Scene, SceneError, load_scene
from .transfer import ColorTF, LabelTable, OpacityTF
from .turntable import turntable
from .volume import Volume, read


def __getattr__(name: str):
    # voxray.Viewer (the notebook viewer) needs anywidget: imported on first use, so that
    # `import voxray` does not (pip install 'voxray[viewer]').
    if name == "Viewer":
        from .viewer.widget import Viewer

        return Viewer
    raise AttributeError(f"module 'voxray' has no attribute {name!r}")


__all__ = [
    "BLEND_MODES",
    "Camera",
    "CancelToken",
    "ColorFileError",
    "ColorTF",
    "Image",
    "ImageReadError",
    "MeshReport",
    "LabelTable",
    "Layer",
    "Light",
    "Mask",
    "Multiscale",
    "OpacityTF",
    "PRESETS",
    "RenderCancelled",
    "Preset",
    "Scene",
    "SceneError",
    "Volume",
    "VoxrayError",
    "VoxrayWarning",
    "__version__",
    "auto_transfer",
    "batch",
    "preset",
    "export_mesh",
    "export_points",
    "load_scene",
    "open",
    "read",
    "render",
    "turntable",
]
