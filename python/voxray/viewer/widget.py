"""``voxray.Viewer``: the viewer's page as a Jupyter widget (anywidget), rendered by the kernel.

The front end is the same TypeScript app as ``voxray view`` (``static/widget.js``); instead of HTTP
it talks to the kernel through the widget's custom messages: ``{"type": "session"}``,
``{"type": "render", "scene", "quality", "seq"}`` (answered with the image as a binary buffer) and
``{"type": "scene", "scene"}`` (load a scene file). The page's scene dict is synced to
:attr:`Viewer.scene` (scene-file schema, explicit camera): read it, save it, or set it from Python.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

import anywidget
import traitlets

from .._atomic import write_text
from ..errors import VoxrayError
from ..image import Image
from ..layer import Layer
from ..scene import Scene
from ..transfer import LabelTable
from ..volume import Volume
from .server import RENDER_BUDGET, check_budget, check_strings, error_reply, log_error
from .session import Superseded, ViewerError, ViewerSession

__all__ = ["Viewer"]

_STATIC = Path(__file__).resolve().parent / "static"


class Viewer(anywidget.AnyWidget):
    """An interactive volume viewer in a notebook: orbit, transfer functions, labels, transforms.

    Parameters
    ----------
    source : path, list of paths/Volumes, Scene, scene dict, or Volume
        Volume files (``.nii.gz``, ``.mhd``, ...), in-memory :class:`voxray.Volume` objects, a
        :class:`voxray.Scene` read from a file, a scene dict, or a scene file (``scene=``).
    labels : colour-table path, LabelTable, or a list of them (one per volume, None to skip)
    label_opacity : float
    size : (width, height)
        The render size (the frame is scaled to the widget's width).
    scene : path, optional
        A scene file (JSON/TOML) instead of ``source``.
    height : int
        Widget height in CSS pixels.
    render_budget : float
        Samples per frame (pixels x samples along the longest ray) the page may ask for; a dearer
        frame is answered with an error naming its cost (``Viewer.render`` has no budget).

    Attributes
    ----------
    scene : dict
        The page's current scene (scene-file schema, explicit camera), kept in sync with the page.

    Examples
    --------
    >>> import voxray
    >>> import os, tempfile
    >>> v = voxray.Viewer("examples/data/frogtissue.mhd", labels="examples/data/colorfile.txt")
    >>> v  # in a notebook: the live view  # doctest: +SKIP
    >>> path = os.path.join(tempfile.mkdtemp(), "frog_view.json")
    >>> v.save(path)  # what the page shows, for `voxray render --scene`
    >>> voxray.Scene.load(path).layers[0].volume.dims
    (500, 470, 136)
    """

    _esm = _STATIC / "widget.js"
    _css = _STATIC / "viewer.css"
    scene = traitlets.Dict().tag(sync=True)
    height = traitlets.Int(600).tag(sync=True)

    def __init__(self, source: Any = None, *, labels: Any = None, label_opacity: float = 1.0,
                 size: Tuple[int, int] = (384, 384), scene: Optional[Union[str, Path]] = None, height: int = 600,
                 render_budget: float = RENDER_BUDGET, **kwargs: Any):
        self._session = _session(source, labels=labels, label_opacity=label_opacity, size=size, scene=scene)
        super().__init__(scene=self._session.initial, height=int(height), **kwargs)
        self.render_budget = float(render_budget)
        self._pending: Optional[Dict[str, Any]] = None
        self._wake = threading.Condition()
        self._worker: Optional[threading.Thread] = None
        self.on_msg(self._on_msg)

    # --- Python side API ----------------------------------------------------------------------

    @property
    def session(self) -> ViewerSession:
        return self._session

    def to_scene(self) -> Scene:
        """The page's current scene as a :class:`voxray.Scene`."""
        return self._session.build(self.scene)

    def render(self) -> Image:
        """The current view rendered by the engine (the still frame the page shows)."""
        return self.to_scene().render()

    def save(self, path: Union[str, Path]) -> None:
        """Writes the current scene as a scene file (``voxray render --scene`` renders it)."""
        path = Path(path)
        if any(str(v.get("path", "")).startswith("memory:") for v in self.scene.get("volumes", [])):
            raise ViewerError("the scene has in-memory volumes (memory:...), which a scene file cannot name; "
                              "open the viewer on files to save it")
        write_text(path, json.dumps(self.scene, indent=2) + "\n")

    def _repr_mimebundle_(self, **kwargs: Any):  # a still PNG next to the live widget, for static renderers
        bundle = super()._repr_mimebundle_(**kwargs)
        if bundle is None:
            return None
        data, meta = bundle
        try:
            data = dict(data)
            data["image/png"] = self.render().to_png()
        except Exception as exc:  # the live widget shows the error; the static PNG is left out
            if not isinstance(exc, VoxrayError):
                log_error("widget still image", exc)
        return data, meta

    # --- messages from the page -------------------------------------------------------------

    def _on_msg(self, _widget: Any, content: Any, buffers: Optional[List[Any]] = None) -> None:
        if not isinstance(content, dict):
            return
        kind = content.get("type")
        if kind == "render":
            # Renders run on a worker thread, newest request first: a drag does not queue frames.
            # The worker is started and retired under the lock, so no request finds one that is
            # about to exit; a replaced request is answered as superseded (every request is answered).
            with self._wake:
                old, self._pending = self._pending, content
                self._wake.notify()
                if self._worker is None:
                    self._worker = threading.Thread(target=self._work, name="voxray-viewer-render", daemon=True)
                    self._worker.start()
            if old is not None:
                self._send_error(old.get("id"), Superseded(f"render {old.get('id')!r} was superseded by a newer one"))
        else:
            self._reply(content)

    def _work(self) -> None:
        while True:
            with self._wake:
                if self._pending is None:
                    self._wake.wait(timeout=30.0)
                    if self._pending is None:
                        self._worker = None
                        return
                content, self._pending = self._pending, None
            self._reply(content)

    def _send_error(self, rid: Any, exc: BaseException) -> None:
        status, message = error_reply(exc)
        if not isinstance(exc, VoxrayError):
            log_error("widget", exc)
        try:
            self.send({"type": "error", "id": rid, "status": status, "error": message})
        except Exception as send_exc:  # the comm is closed: nobody to answer
            log_error("widget reply", send_exc)

    def _reply(self, content: Dict[str, Any]) -> None:
        """Answers one message from the page; any failure, a panicking scene's included, is an error
        reply (the worker thread outlives every scene)."""
        kind, rid = content.get("type"), content.get("id")
        try:
            check_strings(content, "message")
            if kind == "session":
                s = self._session
                self.send({"type": "session", "id": rid, "scene": self.scene or s.initial, "info": s.info(self.scene or None),
                           "source": s.source})
            elif kind == "render":
                quality = content.get("quality", "full")
                scene: Any = content.get("scene")
                check_budget(self._session.build(scene), quality, self.render_budget)
                data, mime, meta = self._session.render(scene, quality=quality)
                self.send({"type": "frame", "id": rid, "mime": mime, "meta": meta}, buffers=[data])
            elif kind == "scene":
                self.send({"type": "scene", "id": rid, **self._session.load(content)})
            else:
                self.send({"type": "error", "id": rid, "status": 400, "error": f"unknown message type {kind!r}"})
        except BaseException as exc:  # every request gets a reply
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            self._send_error(rid, exc)


def _session(source: Any, *, labels: Any, label_opacity: float, size: Tuple[int, int],
             scene: Optional[Union[str, Path]]) -> ViewerSession:
    if scene is not None:
        if source is not None:
            raise ViewerError("give source or scene=, not both")
        return ViewerSession.from_scene_file(scene, size=None)
    if isinstance(source, Scene):
        if source._spec is None:
            raise ViewerError("this Scene was built from in-memory layers; pass its volumes, or a Scene read from a file")
        return ViewerSession.from_scene(source)
    if isinstance(source, dict):
        return ViewerSession.from_dict(source)
    if isinstance(source, (str, Path)) and str(source).lower().endswith((".json", ".toml")):
        return ViewerSession.from_scene_file(source)
    if isinstance(source, Layer):
        raise ViewerError("pass Volumes (or files) and labels=; a Layer's settings are edited in the viewer")
    items = list(source) if isinstance(source, (list, tuple)) else [source]
    if not items or any(i is None for i in items):
        raise ViewerError("give a volume file, a Volume, a list of them, a Scene or scene=FILE")
    if isinstance(labels, (list, tuple)):
        labs = list(labels)
    else:
        labs = [labels] + [None] * (len(items) - 1)
    for item in items:
        if not isinstance(item, (Volume, str, Path)):
            raise ViewerError(f"cannot view a {type(item).__name__}; give volume files or voxray.Volume objects")
    for lab in labs:
        if lab is not None and not isinstance(lab, (LabelTable, str, Path)):
            raise ViewerError(f"labels must be colour-table paths or LabelTables, got {type(lab).__name__}")
    return ViewerSession.from_volumes(items, labels=labs, label_opacity=label_opacity, size=size)
