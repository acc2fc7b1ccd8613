"""The interactive viewer: ``voxray view FILE`` in the browser, :class:`voxray.Viewer` in notebooks.

Both show the same page (TypeScript in ``frontend/``, built into ``static/``); the engine renders on
the Python side (:class:`ViewerSession`) and streams frames to it. See ``docs/viewer.md``.
"""

from __future__ import annotations

from typing import Any

from .server import ViewerServer, is_loopback, serve
from .session import Forbidden, Superseded, ViewerError, ViewerSession

__all__ = ["Forbidden", "Superseded", "Viewer", "ViewerError", "ViewerServer", "ViewerSession", "is_loopback", "serve"]


def __getattr__(name: str) -> Any:
    if name == "Viewer":  # needs anywidget (pip install 'voxray[viewer]'); imported on first use
        from .widget import Viewer

        return Viewer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
