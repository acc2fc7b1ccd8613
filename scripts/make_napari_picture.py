#!/usr/bin/env python3
"""Writes docs/images/napari-plugin.png: napari with voxray's reader and its render dock widget.

Needs a display (run it under `xvfb-run -a` on a server) and `pip install 'voxray[napari]'`:
    xvfb-run -a python scripts/make_napari_picture.py
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

import napari  # noqa: E402
import npe2  # noqa: E402
from PIL import Image  # noqa: E402

import voxray.napari  # noqa: E402


def main() -> int:
    pm = npe2.PluginManager.instance()
    if "voxray" not in pm._manifests:  # run from a clone: register the manifest the entry point names
        pm.register(npe2.PluginManifest.from_file(Path(voxray.napari.__file__).with_name("napari.yaml")))
    viewer = napari.Viewer(show=True)
    viewer.window._qt_window.resize(1400, 760)
    viewer.open(str(ROOT / "examples/data/CT_AVM.nii.gz"), plugin="voxray")
    viewer.open(str(ROOT / "examples/data/CT_AVM_labels.nii.gz"), plugin="voxray")
    _, widget = viewer.window.add_plugin_dock_widget("voxray", "Render with voxray")
    widget.width_px.value, widget.height_px.value = 384, 384
    widget.elevation.value = -90.0
    widget.preset.value = "ct-bone"
    widget.render()
    viewer.layers["CT_AVM"].visible = False
    viewer.layers["CT_AVM_labels"].visible = False
    viewer.reset_view()
    from napari._qt.dialogs.qt_notification import NapariQtNotification

    for toast in viewer.window._qt_window.findChildren(NapariQtNotification):  # napari's PyQt5 notice
        toast.close()
    napari.qt.get_qapp().processEvents()
    out = ROOT / "docs" / "images" / "napari-plugin.png"
    Image.fromarray(viewer.screenshot(canvas_only=False, flash=False)).save(out)
    print(f"wrote {out.relative_to(ROOT)}")
    viewer.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
