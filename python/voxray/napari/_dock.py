"""The ``Render with voxray`` dock widget (imports magicgui, so only napari loads this module)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

from magicgui.widgets import CheckBox, ComboBox, Container, FileEdit, FloatSpinBox, Label, PushButton, SpinBox

from ..errors import VoxrayError
from ..image import Image
from ..presets import PRESETS
from ._widget import OUTPUT_LAYER, render_layers, show_render

NO_PRESET = "(layer colours)"


class RenderWidget(Container):
    """Renders the viewer's visible 3D layers (:func:`voxray.napari.render_layers`) into the
    ``"voxray render"`` layer, or into the file named; :meth:`render` is the button's action."""

    def __init__(self, napari_viewer: Any):  # napari passes the viewer by this parameter's name
        self.viewer = napari_viewer
        self.preset = ComboBox(label="preset", choices=[NO_PRESET, *PRESETS], value=NO_PRESET)
        self.smooth_labels = CheckBox(label="smooth labels", value=True)
        self.shade = CheckBox(label="shade", value=True)
        self.width_px = SpinBox(label="width", value=512, min=16, max=4096)
        self.height_px = SpinBox(label="height", value=512, min=16, max=4096)
        self.azimuth = FloatSpinBox(label="azimuth", value=0.0, min=-360, max=360)
        self.elevation = FloatSpinBox(label="elevation", value=0.0, min=-90, max=90)
        self.path = FileEdit(label="file (optional)", mode="w", filter="*.png", value="")
        self.button = PushButton(text="Render")
        self.status = Label(value="")
        super().__init__(widgets=[self.preset, self.smooth_labels, self.shade, self.width_px, self.height_px,
                                  self.azimuth, self.elevation, self.path, self.button, self.status])
        self.button.changed.connect(self.render)

    def render(self, *_: Any) -> Optional[Image]:
        """Renders now; returns the image, or None with the reason in the status line."""
        try:
            image = render_layers(
                [layer for layer in self.viewer.layers if layer.name != OUTPUT_LAYER],
                preset=None if self.preset.value == NO_PRESET else self.preset.value,
                smooth_labels=self.smooth_labels.value, shade=self.shade.value,
                size=(self.width_px.value, self.height_px.value), azimuth=self.azimuth.value,
                elevation=self.elevation.value)
        except VoxrayError as e:
            self.status.value = str(e)
            return None
        target = self.path.value
        if target is not None and str(target) not in ("", "."):
            image.save(Path(target))
            self.status.value = f"wrote {target}"
        else:
            show_render(self.viewer, image)
            self.status.value = f"rendered {image.width}x{image.height} into the {OUTPUT_LAYER!r} layer"
        return image
