"""The viewer's engine side: one :class:`ViewerSession` per viewer (web page or notebook widget).

The page's state *is* a scene dict in the scene-file schema (``docs/scene-file.md``) with an explicit
camera. The session validates every dict the page sends with the same reader as
``voxray.Scene.load`` (so anything the viewer shows, ``voxray render --scene`` renders the same),
but only lets it name the files the viewer was started with: a path that resolves anywhere else is
refused (:class:`Forbidden`). Volumes are read once and shared; label presence, histograms and
label tables are computed once and cached.

Examples
--------
>>> import numpy as np, voxray
>>> from voxray.viewer import ViewerSession
>>> vol = voxray.Volume(np.arange(8 ** 3, dtype=np.float32).reshape(8, 8, 8), name="ramp")
>>> s = ViewerSession.from_volumes([vol], size=(32, 32))
>>> s.initial["volumes"][0]["path"], s.initial["camera"]["view_angle"]
('memory:ramp', 30.0)
>>> data, mime, meta = s.render(s.initial)
>>> mime, meta["size"]
('image/png', [32, 32])
"""

from __future__ import annotations

import collections
import io
import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from .._colormaps import BUNDLED
from .._colormaps import sample as sample_colormap
from .._engine import CancelToken, anatomical, scene_bounds
from ..camera import Camera
from ..errors import VoxrayError
from ..lighting import parse_lighting
from ..scene import Scene, SceneError, _SceneReader, parse_scene_text
from ..transfer import LabelTable
from ..volume import Volume

__all__ = ["ViewerSession", "ViewerError", "Forbidden", "Superseded", "MAX_SIDE", "COLORMAPS"]

PathLike = Union[str, "os.PathLike[str]"]

#: Largest image side the viewer renders (the page's size inputs are clamped to it).
MAX_SIDE = 2048
#: Colour maps offered by the page's colormap menu: the ones bundled with voxray.
COLORMAPS = BUNDLED
#: Pixels of a fast (while-moving) frame at most; its sample distance is doubled.
FAST_PIXELS = 160 * 160
#: A fast frame is drawn like a full one (full size, the scene's sample distance) when the last full
#: frame of that size came from a GPU within this many milliseconds: such a GPU keeps up anyway.
INTERACTIVE_MS = 40.0
MEMORY = "memory:"
#: Pixel samples one pass of a path-traced frame adds at most (a pass also at most doubles the
#: samples so far): passes stay short at large sizes, so refined frames keep coming.
PATH_PASS_SAMPLES = 1 << 19
#: Path-traced accumulations kept at once (one per client, the least recently used dropped).
MAX_ACCUMULATIONS = 2


class ViewerError(VoxrayError):
    """A request the viewer cannot serve; ``status`` is the HTTP status to answer with."""

    status = 400


class Forbidden(ViewerError):
    """A scene names a file the viewer was not started with."""

    status = 403


class Superseded(ViewerError):
    """A newer frame was requested by the same client before this one started rendering."""

    status = 409


def _compact(points: Sequence[Sequence[float]]) -> List[List[float]]:
    """Core points ``(x, *values, midpoint, sharpness)`` as scene-file points (VTK defaults dropped)."""
    out = []
    for p in points:
        p = [float(v) for v in p]
        if len(p) >= 4 and p[-2] == 0.5 and p[-1] == 0.0:
            p = p[:-2]
        out.append(p)
    return out


def _simplify(points: List[List[float]], width: int, tol: float = 1e-6) -> List[List[float]]:
    """Drops interior points that linear interpolation between their neighbours reproduces within
    ``tol`` (a colour map sampled at 256 points, such as the linear ``gray``, becomes a few points
    the editor can show). ``width`` is the length of a plain point (4 colour, 2 opacity); points
    with a midpoint or sharpness of their own, and the segments they start, are kept.

    Examples
    --------
    >>> _simplify([[0, 0], [1, 0.5], [2, 1], [3, 0]], 2)
    [[0, 0], [2, 1], [3, 0]]
    >>> _simplify([[0, 0, 0.3, 0], [1, 0.5], [2, 1]], 2)
    [[0, 0, 0.3, 0], [1, 0.5], [2, 1]]
    """
    if len(points) <= 2:
        return points
    keep = [0]
    i = 0
    while i < len(points) - 1:
        j = i + 1
        while len(points[i]) == width and j + 1 < len(points) and len(points[j]) == width:
            a, b = np.asarray(points[i][:width], float), np.asarray(points[j + 1][:width], float)
            inner = np.asarray([q[:width] for q in points[i + 1:j + 1]], float)
            t = (inner[:, 0] - a[0]) / (b[0] - a[0])
            line = a[1:] + t[:, None] * (b[1:] - a[1:])
            if np.max(np.abs(line - inner[:, 1:])) > tol:
                break
            j += 1
        keep.append(j)
        i = j
    return [points[k] for k in keep]


class _SessionReader(_SceneReader):
    """The scene reader with the session's allowlist, volume cache and label-table cache."""

    def __init__(self, session: "ViewerSession", source: str):
        super().__init__(source, session.base)
        self.session = session

    def path(self, where: str, value: Any) -> Path:
        return Path(self.session.resolve(self.text(where, value), f"{self.source}: {where}"))

    def volume(self, where: str, value: Any) -> Volume:
        key = self.session.resolve(self.text(where, value), f"{self.source}: {where}")
        try:
            return self.session.volume(key)
        except VoxrayError as exc:
            raise self.fail(where, str(exc)) from None

    def label_table(self, at: str, spec: Mapping[str, Any], volume: Volume) -> LabelTable:
        ref = spec["labels"]
        key = self.session.resolve(self.text(f"{at}.labels", ref), f"{self.source}: {at}.labels")
        cache_key = (key, json.dumps(spec.get("label_opacity", 1.0)), json.dumps(spec.get("label_background", 0)), id(volume))
        with self.session._lock:
            table = self.session._tables.get(cache_key)
        if table is None:
            if key.startswith(MEMORY):
                table = self.session._memory_tables[key]
                if "label_opacity" in spec or "label_background" in spec:
                    raise self.fail(f"{at}.labels", "an in-memory label table keeps its own opacity and background")
            else:
                table = super().label_table(at, spec, volume)
            with self.session._lock:
                self.session._tables[cache_key] = table
        return table


class ViewerSession:
    """What one viewer may show, and the renders of it.

    Parameters
    ----------
    spec : dict
        The starting scene (scene-file schema). Its paths resolve against ``base_dir``.
    base_dir : path
        Folder relative paths resolve against (the scene file's folder, or the working directory).
    allowed : iterable of paths
        The files (volumes and label tables) scenes may name; every other path is refused.
    memory_volumes, memory_tables : dict, optional
        In-memory volumes and label tables (notebooks), named ``memory:NAME`` in the scene.
    """

    def __init__(self, spec: Mapping[str, Any], *, base_dir: Optional[PathLike] = None, allowed: Iterable[PathLike] = (),
                 memory_volumes: Optional[Mapping[str, Volume]] = None,
                 memory_tables: Optional[Mapping[str, LabelTable]] = None, source: str = "scene",
                 preloaded: Optional[Mapping[str, Volume]] = None):
        self.base = Path(base_dir if base_dir is not None else Path.cwd()).absolute()
        self.allowed = {os.path.realpath(os.fspath(p)) for p in allowed}
        self._memory_volumes: Dict[str, Volume] = dict(memory_volumes or {})
        self._memory_tables: Dict[str, LabelTable] = dict(memory_tables or {})
        self._lock = threading.RLock()
        self._render_lock = threading.Lock()
        self._volumes: Dict[str, Volume] = dict(self._memory_volumes)
        for key, vol in (preloaded or {}).items():  # volumes already read (a loaded Scene's), by real path
            if os.path.realpath(key) in self.allowed:
                self._volumes[os.path.realpath(key)] = vol
        self._tables: Dict[Any, LabelTable] = {}
        self._info: Dict[str, Dict[str, Any]] = {}
        self._latest: Dict[str, int] = {}
        # The engine, size and milliseconds of the last full frame (see INTERACTIVE_MS).
        self._last_full: Optional[Tuple[str, Tuple[int, int], float]] = None
        # Multiscale stores: per client its last two cameras, and the read-ahead of the bricks
        # one camera step further (prefetch_ahead).
        self._last_camera: Dict[Optional[str], Tuple[Any, Any]] = {}
        self._prefetch: Optional[threading.Thread] = None
        self.prefetch_error: Optional[BaseException] = None
        #: A ``distributed.Client``: frames render on its cluster, sort-last (``voxray view
        #: --scheduler``/``--workers``; :meth:`render_on_cluster`), else None (this process).
        self.cluster: Any = None
        # Path tracing: per client, the scene (canonical JSON) and its PathTracer, which each full
        # frame of the same scene refines by one pass; another scene (a camera move) restarts it.
        self._accumulations: "collections.OrderedDict[Any, Tuple[str, Any]]" = collections.OrderedDict()
        self.source = source
        self.initial = self.normalize(spec, source=source)

    # --- construction ---------------------------------------------------------------------

    @classmethod
    def from_files(cls, files: Sequence[PathLike], *, labels: Sequence[Optional[PathLike]] = (),
                   label_opacity: float = 1.0, size: Tuple[int, int] = (512, 512)) -> "ViewerSession":
        """A session on volume files; ``labels[n]`` (a colour table or None) belongs to ``files[n]``."""
        if not files:
            raise ViewerError("give at least one volume file")
        labels = list(labels)
        if len(labels) > len(files):
            raise ViewerError(f"{len(labels)} --labels for {len(files)} files: the n-th --labels belongs to the n-th file")
        labels += [None] * (len(files) - len(labels))
        volumes, allowed, names = [], [], set()
        for f, lab in zip(files, labels):
            path = Path(f)
            if not path.exists():
                raise ViewerError(f"{path}: no such file or directory")
            allowed.append(path)
            name = _unique_name(_stem(path), names)
            v: Dict[str, Any] = {"path": os.path.realpath(path), "name": name}
            if lab is not None:
                lab = Path(lab)
                if not lab.exists():
                    raise ViewerError(f"{lab}: no such file or directory")
                allowed.append(lab)
                v["labels"] = os.path.realpath(lab)
                if label_opacity != 1.0:
                    v["label_opacity"] = float(label_opacity)
            volumes.append(v)
        return cls({"volumes": volumes, "size": [int(size[0]), int(size[1])]}, base_dir=Path.cwd(), allowed=allowed,
                   source="voxray view")

    @classmethod
    def from_scene_file(cls, path: PathLike, *, size: Optional[Tuple[int, int]] = None) -> "ViewerSession":
        """A session on a scene file: it may name the volumes and label tables the file names."""
        path = Path(path)
        scene = Scene.load(path)  # validates it and reports errors against the file
        return cls.from_scene(scene, size=size, source=str(path))

    @classmethod
    def from_scene(cls, scene: Scene, *, size: Optional[Tuple[int, int]] = None, source: str = "scene") -> "ViewerSession":
        """A session on a :class:`voxray.Scene` read from a file (``Scene.load``/``from_dict``); its
        volumes are reused, not read again."""
        spec = scene.to_dict()
        base = scene._base if scene._base is not None else Path.cwd()
        if size is not None:
            spec["size"] = [int(size[0]), int(size[1])]
        preloaded = {}
        for v, layer in zip(spec.get("volumes", []), scene.layers):
            p = Path(v["path"])
            preloaded[str(p if p.is_absolute() else base / p)] = layer.volume
        return cls(spec, base_dir=base, allowed=_scene_files(spec, base), source=source, preloaded=preloaded)

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], *, base_dir: Optional[PathLike] = None,
                  size: Optional[Tuple[int, int]] = None) -> "ViewerSession":
        """A session on a scene dict; it may name the files the dict names."""
        base = Path(base_dir if base_dir is not None else Path.cwd()).absolute()
        spec = json.loads(json.dumps(spec))
        if size is not None:
            spec["size"] = [int(size[0]), int(size[1])]
        return cls(spec, base_dir=base, allowed=_scene_files(spec, base))

    @classmethod
    def from_volumes(cls, items: Sequence[Any], *, labels: Sequence[Optional[Any]] = (), label_opacity: float = 1.0,
                     size: Tuple[int, int] = (512, 512)) -> "ViewerSession":
        """A session on in-memory :class:`voxray.Volume` objects and/or file paths (notebooks).

        ``labels[n]`` is a :class:`voxray.LabelTable`, a colour-table path or None for ``items[n]``.
        In-memory volumes appear in the scene as ``memory:NAME``: such a scene renders in this
        session (and :meth:`build` gives a :class:`voxray.Scene`), but a saved file of it names no file.
        """
        labels = list(labels) + [None] * (len(items) - len(labels))
        volumes, allowed, memory, tables, names = [], [], {}, {}, set()
        for n, (item, lab) in enumerate(zip(items, labels)):
            if isinstance(item, Volume):
                name = _unique_name(_stem(Path(item.name)) if item.name else f"volume{n}", names)
                key = MEMORY + name
                memory[key] = item
                v: Dict[str, Any] = {"path": key, "name": name}
            else:
                path = Path(item)
                if not path.exists():
                    raise ViewerError(f"{path}: no such file or directory")
                allowed.append(path)
                name = _unique_name(_stem(path), names)
                v = {"path": os.path.realpath(path), "name": name}
            if isinstance(lab, LabelTable):
                key = f"{MEMORY}labels:{name}"
                tables[key] = lab
                v["labels"] = key
            elif lab is not None:
                allowed.append(Path(lab))
                v["labels"] = os.path.realpath(lab)
                if label_opacity != 1.0:
                    v["label_opacity"] = float(label_opacity)
            volumes.append(v)
        return cls({"volumes": volumes, "size": [int(size[0]), int(size[1])]}, allowed=allowed, memory_volumes=memory,
                   memory_tables=tables, source="viewer")

    # --- files ----------------------------------------------------------------------------

    def resolve(self, text: str, where: str = "path") -> str:
        """The cache key of a path a scene names (its real path), if the viewer may read it."""
        if text in self._memory_volumes or text in self._memory_tables:
            return text
        p = Path(text)
        if not p.is_absolute():
            p = self.base / p
        real = os.path.realpath(p)
        if real not in self.allowed:
            raise Forbidden(f"{where}: {text!r} is not one of the files this viewer was started with")
        return real

    def volume(self, key: str) -> Volume:
        with self._lock:
            vol = self._volumes.get(key)
        if vol is None:
            from ..scene import scene_volume

            vol = scene_volume(key)  # an OME-Zarr store: its proxy, drawn from the bricks in view
            if vol._multiscale is not None:
                # Frames show what is in memory and the read-ahead fetches the rest (refined by
                # the page's next request), so no frame waits for the store.
                vol._multiscale.progressive = True
            with self._lock:
                vol = self._volumes.setdefault(key, vol)
        return vol

    # --- scenes ---------------------------------------------------------------------------

    def build(self, spec: Mapping[str, Any], *, source: Optional[str] = None) -> Scene:
        """The :class:`voxray.Scene` of a scene dict, checked as the scene file is."""
        if not isinstance(spec, Mapping):
            raise ViewerError(f"a scene is an object with a 'volumes' list, got {type(spec).__name__}")
        for n, image in _light_images(spec):  # a light's image is a file the server would read
            self.resolve(image, f"{source or 'scene'}: lights[{n}].image")
        try:
            return _SessionReader(self, source or "scene").scene(spec)
        except Forbidden:
            raise
        except VoxrayError as exc:
            raise ViewerError(str(exc)) from None

    def normalize(self, spec: Mapping[str, Any], *, source: Optional[str] = None) -> Dict[str, Any]:
        """The scene dict as the page keeps it: real paths, explicit transfer functions (presets and
        colour maps expanded into points, points that lie on the line between their neighbours
        within 1e-6 dropped), explicit shading and blend, an explicit camera, size, background and
        overlap. It renders the same as ``spec`` (to the last bit but for a rare 1/255 from the
        dropped points)."""
        scene = self.build(spec, source=source)
        out: Dict[str, Any] = json.loads(json.dumps(spec))
        for v, layer in zip(out["volumes"], scene.layers):
            v["path"] = self.resolve(v["path"])
            kw = layer._kwargs
            if "labels" in v:
                v["labels"] = self.resolve(v["labels"])
            else:
                for key in ("preset", "cmap", "range"):
                    v.pop(key, None)
                v["color"] = _simplify(_compact(kw["color"]), 4)
                v["opacity"] = _simplify(_compact(kw["opacity"]), 2)
                if "gradient_opacity" in kw:
                    v["gradient_opacity"] = _compact(kw["gradient_opacity"])
                else:
                    v.pop("gradient_opacity", None)
            for key in ("blend", "interpolation", "classify_first", "shade", "ambient", "diffuse", "specular",
                        "specular_power", "opacity_unit_distance", "visible"):
                v[key] = kw[key]
            if kw["blend"] != "iso":
                v.pop("iso", None)
            else:
                v["iso"] = list(kw["iso_values"])
        width, height = scene.size
        view = dict(scene.view)
        parallel = view.pop("parallel")
        if scene.camera is None:
            cam = Camera.looking_at(scene_bounds(scene.layers), aspect=width / height, parallel=parallel,
                                    anatomical=anatomical(scene.layers), **view)
        else:
            cam = scene.camera.copy().orbit(**view)
        out["camera"] = camera_dict(cam)
        out["size"] = [width, height]
        out["background"] = None if scene.background is None else list(scene.background)
        out["overlap"] = scene.overlap
        return out

    def load(self, request: Mapping[str, Any]) -> Dict[str, Any]:
        """A scene the page loads: ``{"scene": dict}`` or ``{"text": ..., "format": "json"|"toml"}``
        (a scene file's contents), with ``source`` (its name, for messages). Relative paths resolve
        against the session's folder. Returns ``{"scene", "info"}``, normalised."""
        source = str(request.get("source") or "scene")
        if "text" in request:
            text, fmt = request.get("text"), str(request.get("format") or "json").lower()
            if not isinstance(text, str):
                raise ViewerError(f"{source}: the scene file's text must be a string")
            try:
                spec = parse_scene_text(text, format=fmt if fmt == "toml" else "json", source=source)
            except SceneError as exc:
                raise ViewerError(str(exc)) from None
        else:
            spec = request.get("scene")
        scene = self.normalize(spec, source=source)
        return {"scene": scene, "info": self.info(scene)}

    # --- what the page draws its editors from ---------------------------------------------------

    def volume_info(self, key: str) -> Dict[str, Any]:
        """Geometry, value range, a 256-bin histogram and (for integer data) the values present."""
        with self._lock:
            if key in self._info:
                return self._info[key]
        vol = self.volume(key)
        a = vol.array
        lo, hi = (float(v) for v in vol.range)
        info: Dict[str, Any] = {
            "path": key, "name": vol.name, "dims": list(vol.dims), "dtype": str(vol.dtype), "range": [lo, hi],
            "spacing": list(vol.spacing), "bounds": list(vol.bounds),
            "world_from_index": np.asarray(vol.world_from_index).tolist(),
            "histogram": _histogram(a, lo, hi), "values": None,
        }
        ms = vol._multiscale
        if ms is not None:
            # The histogram and values above are the coarsest level's (the proxy's voxels).
            # Geometry of the finest level (crop boxes are in its voxel indices), the rest the proxy's.
            from ..outofcore import _level_bounds

            fine = ms.levels[0]
            info.update(dims=list(fine.shape[::-1]), spacing=list(fine.spacing), bounds=list(_level_bounds(fine)),
                        world_from_index=[[fine.spacing[0], 0, 0, fine.origin[0]], [0, fine.spacing[1], 0, fine.origin[1]],
                                          [0, 0, fine.spacing[2], fine.origin[2]], [0, 0, 0, 1]])
            info["multiscale"] = {"levels": [{"shape": list(lv.shape[::-1]), "chunks": list(lv.chunks[::-1]),
                                              "spacing": list(lv.spacing)} for lv in ms.levels],
                                  "histogram_level": len(ms.levels) - 1}
        if a.dtype.kind in "iu" and hi - lo <= 65535:
            counts = _bincount(a, int(lo), int(hi))
            ids = np.nonzero(counts)[0]
            info["values"] = {"ids": (ids + int(lo)).tolist(), "counts": counts[ids].tolist()}
        with self._lock:
            self._info[key] = info
        return info

    def table_info(self, scene: Scene) -> List[Optional[List[Dict[str, Any]]]]:
        """Per layer: the label table's entries as drawn (id, name, colour, opacity, visible), or None."""
        out: List[Optional[List[Dict[str, Any]]]] = []
        for layer in scene.layers:
            t = layer.labels
            if t is None:
                out.append(None)
                continue
            rows = []
            for label in t.labels():
                r, g, b = t._colors[label]
                rows.append({"id": label, "name": t.names.get(label, ""), "color": [r, g, b],
                             "opacity": t._opacity[label], "visible": t._visible[label]})
            out.append(rows)
        return out

    def info(self, spec: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
        """Everything the page needs next to a scene: per-volume info (by path), the label tables of
        the scene's layers (without the scene's overrides), colour maps and presets."""
        spec = self.initial if spec is None else spec
        base = json.loads(json.dumps(spec))
        for v in base.get("volumes", []):
            v.pop("label_overrides", None)
        scene = self.build(base)
        volumes = {}
        for v in base["volumes"]:
            key = self.resolve(v["path"])
            volumes[key] = self.volume_info(key)
        return {"volumes": volumes, "tables": self.table_info(scene), "colormaps": _colormaps(),
                "presets": _presets(), "max_side": MAX_SIDE}

    # --- rendering --------------------------------------------------------------------------

    def render(self, spec: Mapping[str, Any], *, quality: str = "full", client: Optional[str] = None,
               seq: Optional[int] = None, cancel: Optional[CancelToken] = None) -> Tuple[bytes, str, Dict[str, Any]]:
        """Renders a scene dict; returns (encoded image, MIME type, metadata).

        ``quality="full"`` is the scene exactly as ``voxray render --scene`` renders it, as PNG.
        ``"fast"`` (while the pointer moves) is at most :data:`FAST_PIXELS` pixels with twice the
        sample distance, as JPEG (PNG with a transparent background). With ``client`` and ``seq``,
        a request that a newer one of the same client overtook before it started raises
        :class:`Superseded` instead of rendering. ``cancel`` stops the frame early
        (:class:`voxray.RenderCancelled`).
        """
        if quality not in ("full", "fast"):
            raise ViewerError(f"quality={quality!r}; choose 'full' or 'fast'")
        if client is not None and seq is not None:
            with self._lock:
                self._latest[client] = max(self._latest.get(client, -1), int(seq))
        scene = self.build(spec)
        width, height = scene.size
        if width > MAX_SIDE or height > MAX_SIDE:
            raise ViewerError(f"size {width}x{height}: the viewer renders at most {MAX_SIDE} pixels per side")
        if parse_lighting(scene.lighting)[0] == "path":
            return self._render_path(spec, scene, quality=quality, client=client, seq=seq, cancel=cancel)
        kwargs: Dict[str, Any] = {}
        if quality == "fast" and not self.gpu_keeps_up((width, height)):
            k = min(1.0, math.sqrt(FAST_PIXELS / float(width * height)))
            kwargs["size"] = (max(1, round(width * k)), max(1, round(height * k)))
            step = scene.sample_distance
            if step is None:
                visible = [layer for layer in scene.layers if layer.visible] or scene.layers
                step = min(min(layer.volume.spacing) for layer in visible)
            scene.sample_distance = 2.0 * float(step)
        with self._render_lock:
            if client is not None and seq is not None and self._latest.get(client, -1) > int(seq):
                raise Superseded(f"frame {seq} was superseded by frame {self._latest[client]}")
            t0 = time.perf_counter()
            try:
                if self.cluster is not None:
                    img = self.render_on_cluster(scene, kwargs.get("size", scene.size))
                else:
                    img = scene.render(cancel=cancel, **kwargs)
            except VoxrayError as exc:
                raise ViewerError(str(exc)) from None
            ms = (time.perf_counter() - t0) * 1000.0
            if quality == "full":
                self._last_full = (img.backend, (width, height), ms)
        data, mime = _encode(img, quality)
        meta = {"size": [img.width, img.height], "render_ms": round(ms, 2), "quality": quality, "seq": seq,
                "backend": img.backend}
        # Per multiscale layer: the level this frame drew and its bricks (in view, read, skipped).
        frames = [dict(layer=n, levels=len(layer.volume._multiscale.levels), **layer.volume._multiscale.last_frame)
                  for n, layer in enumerate(scene.layers)
                  if layer.volume._multiscale is not None and layer.volume._multiscale.last_frame is not None]
        if frames and self.cluster is None:
            meta["multiscale"] = frames
            self.prefetch_ahead(scene, img.camera, (img.width, img.height), client)
        return data, mime, meta

    def render_on_cluster(self, scene: Scene, size: Tuple[int, int]) -> Any:
        """A frame of ``scene`` rendered on :attr:`cluster`, sort-last
        (:func:`voxray.distributed.render_on_cluster`): each store at the level whose voxel
        projects to about one pixel at ``size`` (a fast frame's smaller size picks a coarser
        one), its bricks read by the workers themselves. The scene's layers must be multiscale
        stores on one grid, without transforms or per-layer clip planes (what a distributed
        render draws); masks and the hidden label layers they read are kept."""
        from .._engine import frame_camera
        from ..distributed import render_on_cluster, scene_layers
        from ..outofcore import choose_level

        width, height = size
        # The camera Scene.render would draw with (anatomical default view included).
        camera = frame_camera(scene.layers, scene.camera, (width, height), **scene.view)
        # Each store at the level whose voxel is about a pixel at this size; the hidden layers a
        # mask reads are kept, masks naming them by index (scene_layers).
        try:
            layers = scene_layers(scene, level=lambda ms: ms.level if ms.level is not None else choose_level(
                ms, camera, width, height, lod_bias=ms.lod_bias))
        except VoxrayError as exc:
            raise ViewerError(str(exc)) from None
        levels = [layer.level for layer in layers]
        if not layers:
            raise ViewerError("every volume is hidden; nothing to draw")
        img = render_on_cluster(layers, self.cluster, camera=camera, size=(width, height), background=scene.background,
                                sample_distance=scene.sample_distance, clip_planes=scene.clip_planes,
                                world_crop=scene.world_crop, overlap=scene.overlap)
        img.camera = camera
        workers = len(self.cluster.scheduler_info().get("workers", {}))
        img.backend = f"dask: {workers} worker{'s' if workers != 1 else ''}, level {', '.join(map(str, levels))}"
        return img

    def prefetch_ahead(self, scene: Scene, camera: Any, size: Tuple[int, int], client: Optional[str] = None) -> None:
        """After a frame of a scene with multiscale stores: read, in a thread, the bricks the frame
        lacked (its stores are progressive: a frame draws what is in memory, coarser where a
        brick is missing, and says how many are in ``missing``), else those of the camera one
        step further along the client's motion (:func:`voxray.outofcore.next_camera`), so that
        the next frame of a steady orbit or pan reads from the cache. One read-ahead at a time (a
        frame that finds one running starts none); its errors do not reach a frame (the frame's
        own reads report them) and are kept in :attr:`prefetch_error`."""
        from ..outofcore import next_camera

        with self._lock:
            # The camera before the client's current one: a frame drawn again at the same camera
            # (a refinement) keeps the motion it continues.
            previous, current = self._last_camera.get(client, (None, None))
            if current is None or tuple(current.position) != tuple(camera.position) or \
                    tuple(current.focal_point) != tuple(camera.focal_point):
                previous, current = current, camera.copy()
                self._last_camera[client] = (previous, current)
            busy = self._prefetch is not None and self._prefetch.is_alive()
        sources = [layer._frame_source for layer in scene.layers if layer._frame_source is not None]
        if busy:
            return
        if any((ms.last_frame or {}).get("missing") for ms, _, _ in sources):
            ahead = camera  # this view first: the page asks for it again once its bricks are in
        elif previous is None:
            return
        else:
            ahead = next_camera(previous, camera)

        def run() -> None:
            try:
                for ms, drawing, _ in sources:
                    ms.prefetch(ahead, size[0], size[1], **drawing)
            except Exception as exc:  # noqa: BLE001 - a read-ahead only; the next frame reads for itself
                self.prefetch_error = exc

        self._prefetch = threading.Thread(target=run, name="voxray-prefetch", daemon=True)
        self._prefetch.start()

    def wait_prefetch(self, timeout: Optional[float] = None) -> None:
        """Waits for the running read-ahead (:meth:`prefetch_ahead`), if any."""
        thread = self._prefetch
        if thread is not None:
            thread.join(timeout)

    def _render_path(self, spec: Mapping[str, Any], scene: Scene, *, quality: str, client: Optional[str],
                     seq: Optional[int], cancel: Optional[CancelToken]) -> Tuple[bytes, str, Dict[str, Any]]:
        """A path-traced frame. ``"full"``: one more pass of the client's accumulation of this scene
        (a new accumulation when the scene differs from the last one, e.g. the camera moved);
        the metadata's ``samples`` and ``spp`` say how far it is, ``restarted`` whether it began
        anew. Once ``samples == spp`` the same image is sent again without rendering. ``"fast"``:
        one sample per pixel at the fast size, not accumulated."""
        with self._render_lock:
            if client is not None and seq is not None and self._latest.get(client, -1) > int(seq):
                raise Superseded(f"frame {seq} was superseded by frame {self._latest[client]}")
            t0 = time.perf_counter()
            restarted = False
            try:
                if quality == "fast":
                    width, height = scene.size
                    k = min(1.0, math.sqrt(FAST_PIXELS / float(width * height)))
                    tracer = scene.path_tracer(size=(max(1, round(width * k)), max(1, round(height * k))), spp=1)
                    tracer.add(1, cancel=cancel)
                else:
                    key = json.dumps(spec, sort_keys=True, separators=(",", ":"))
                    held = self._accumulations.get(client)
                    if held is None or held[0] != key:
                        held = (key, scene.path_tracer())
                        restarted = True
                    self._accumulations[client] = held
                    self._accumulations.move_to_end(client)
                    while len(self._accumulations) > MAX_ACCUMULATIONS:
                        self._accumulations.popitem(last=False)
                    tracer = held[1]
                    todo = tracer.settings.spp - tracer.samples
                    if todo > 0:
                        # A cancelled pass adds nothing, so the accumulation stays consistent.
                        budget = max(1, PATH_PASS_SAMPLES // (tracer.width * tracer.height))
                        tracer.add(min(todo, max(1, tracer.samples), budget), cancel=cancel)
                img = tracer.image()
            except VoxrayError as exc:
                raise ViewerError(str(exc)) from None
            ms = (time.perf_counter() - t0) * 1000.0
        data, mime = _encode(img, quality)
        return data, mime, {"size": [img.width, img.height], "render_ms": round(ms, 2), "quality": quality,
                            "seq": seq, "backend": img.backend, "lighting": "path", "samples": img.samples,
                            "spp": tracer.settings.spp, "restarted": restarted}

    def gpu_keeps_up(self, size: Tuple[int, int]) -> bool:
        """Whether the last full frame of this size came from a GPU within :data:`INTERACTIVE_MS`:
        then fast frames are drawn at full quality too."""
        last = self._last_full
        return last is not None and last[0].startswith("gpu") and last[1] == tuple(size) and last[2] <= INTERACTIVE_MS


def _encode(img: Any, quality: str) -> Tuple[bytes, str]:
    """A frame as the page gets it: JPEG for an opaque fast frame, else PNG."""
    from PIL import Image as PILImage

    buf = io.BytesIO()
    if quality == "fast" and img.background is not None:
        PILImage.fromarray(img.rgba[..., :3], mode="RGB").save(buf, format="JPEG", quality=85)
        return buf.getvalue(), "image/jpeg"
    PILImage.fromarray(img.rgba, mode="RGBA").save(buf, format="PNG", compress_level=1)
    return buf.getvalue(), "image/png"


def _light_images(spec: Mapping[str, Any]) -> List[Tuple[int, str]]:
    """``(index, path)`` of each light of a scene dict that names an image file (environments)."""
    lights = spec.get("lights")
    if isinstance(lights, Mapping):
        lights = [lights]
    if not isinstance(lights, list):
        return []
    return [(n, light["image"]) for n, light in enumerate(lights)
            if isinstance(light, Mapping) and isinstance(light.get("image"), str)]


def camera_dict(cam: Camera) -> Dict[str, Any]:
    """A camera as the scene file's explicit ``camera`` object."""
    return {"position": [float(v) for v in cam.position], "focal_point": [float(v) for v in cam.focal_point],
            "view_up": [float(v) for v in cam.view_up], "view_angle": float(cam.view_angle),
            "parallel_scale": float(cam.parallel_scale), "parallel": bool(cam.parallel_projection)}


def _stem(path: Path) -> str:
    name = path.name
    for ext in (".nii.gz", ".mhd", ".mha", ".nrrd", ".nii", ".vtk", ".nhdr"):
        if name.lower().endswith(ext):
            return name[: -len(ext)] or name
    return name


def _unique_name(name: str, taken: set) -> str:
    out, n = name, 2
    while out in taken:
        out, n = f"{name}-{n}", n + 1
    taken.add(out)
    return out


def _scene_files(spec: Mapping[str, Any], base: Path) -> List[Path]:
    files = []
    for v in spec.get("volumes", []) if isinstance(spec, Mapping) else []:
        if isinstance(v, Mapping):
            for key in ("path", "labels"):
                if isinstance(v.get(key), str) and v[key]:
                    p = Path(v[key])
                    files.append(p if p.is_absolute() else base / p)
    for _, image in _light_images(spec) if isinstance(spec, Mapping) else []:
        files.append(Path(image) if Path(image).is_absolute() else base / image)
    return files


def _histogram(a: np.ndarray, lo: float, hi: float, bins: int = 256) -> Dict[str, Any]:
    flat = a.reshape(-1)
    if flat.size > 4_000_000:  # a display histogram: every k-th voxel is plenty
        flat = flat[:: int(math.ceil(flat.size / 4_000_000))]
    if hi <= lo:
        counts = np.zeros(bins, np.int64)
        counts[0] = flat.size
    else:
        counts, _ = np.histogram(flat, bins=bins, range=(lo, hi))
    return {"range": [lo, hi], "counts": counts.astype(np.int64).tolist()}


def _bincount(a: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Exact counts of every integer value in [lo, hi], in slabs (bounded memory)."""
    counts = np.zeros(hi - lo + 1, np.int64)
    for k in range(0, a.shape[0], 16):
        slab = a[k:k + 16].reshape(-1)
        if lo != 0:
            slab = slab.astype(np.int64) - lo
        counts += np.bincount(slab, minlength=hi - lo + 1)[: hi - lo + 1]
    return counts


_COLORMAP_CACHE: Dict[str, List[List[float]]] = {}


def _colormaps() -> Dict[str, List[List[float]]]:
    if not _COLORMAP_CACHE:
        for name in COLORMAPS:
            rgb = sample_colormap(name, np.linspace(0.0, 1.0, 33))
            _COLORMAP_CACHE[name] = [[round(float(c), 6) for c in row] for row in rgb]
    return _COLORMAP_CACHE


def _presets() -> List[Dict[str, Any]]:
    from ..presets import PRESETS

    out = []
    for p in PRESETS.values():
        go = p.gradient_opacity
        if go is not None and all(pt[1] == 1.0 for pt in go.points):
            go = None
        out.append({"name": p.name, "description": p.description, "units": p.units, "blend": p.blend,
                    "shade": p.shade, "ambient": p.ambient, "diffuse": p.diffuse, "specular": p.specular,
                    "specular_power": p.specular_power, "color": _compact(p.color.points),
                    "opacity": _compact(p.opacity.points),
                    "gradient_opacity": None if go is None else _compact(go.points)})
    return out
