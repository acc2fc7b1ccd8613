"""Scenes: several volumes with their transfer functions and transforms, and a view, in one object
that Python, the CLI (``voxray render --scene``) and the viewer share, saved as a JSON file.

The file format is documented in ``docs/scene-file.md``. Every key is checked: unknown keys,
missing files, bad transforms, NaNs and mismatched label tables are errors that name the key (as
``volumes[1].transform``) and the file, raised before anything is rendered.
"""

from __future__ import annotations

import difflib
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from ._atomic import write_text
from ._engine import BACKENDS, MAX_IMAGE_SIDE, CancelToken, _size, frame_camera, render_layers, scene_bounds
from ._paths import input_problem
from .camera import Camera
from .errors import VoxrayError
from .image import Image
from .layer import BLEND_MODES, Layer, Mask, _box, _planes, _transform, check_labels_fit
from .transfer import ColorTF, LabelTable, OpacityTF
from .volume import Volume

if TYPE_CHECKING:
    from .pathtrace import PathTracer

__all__ = ["Scene", "SceneError", "load_scene", "parse_scene_text"]

PathLike = Union[str, "os.PathLike[str]"]

TOP_KEYS = {
    "volumes": "list of volume objects (at least one)",
    "overlap": '"mix" (default) or "over"',
    "camera": "object: azimuth, elevation, roll, zoom, dolly, parallel, position, focal_point, view_up, view_angle, "
              "parallel_scale",
    "size": "[width, height] in pixels",
    "background": "[r, g, b] in [0, 1], or null for transparent",
    "sample_distance": "world distance between samples (default: the finest voxel spacing)",
    "clip_planes": "list of [ox, oy, oz, nx, ny, nz] world planes for every volume",
    "crop": "world box [x0, x1, y0, y1, z0, z1] for every volume",
    "description": "free text",
    "backend": '"auto" (default: a hardware GPU, else the CPU), "cpu", "gpu" or "gpu-software"',
    "lighting": '"headlight" (default), "shadows", "ao", "path", or {"mode": ..., options} (docs/lighting.md)',
    "lights": 'list of lights: {"kind": "directional", "direction": [x, y, z]} or "point" with "position", ...',
}
VOLUME_KEYS = {
    "path": "image file or DICOM folder, relative to the scene file",
    "name": "a name to refer to the volume (masks)",
    "labels": "label colour table file (index,name,R,G,B; .ctbl; ITK-SNAP; FreeSurfer LUT)",
    "label_opacity": "opacity of every label (default 1)",
    "label_background": "label id drawn transparent (default 0; null for none)",
    "label_overrides": 'per-label edits: {"<id>": {"color": [r, g, b], "opacity": a, "visible": false}}',
    "preset": "a named transfer function (voxray presets)",
    "cmap": "matplotlib colormap name",
    "range": "[lo, hi] of the colormap and opacity ramp",
    "opacity": "maximum of the opacity ramp, or a list of [x, a] points",
    "color": "list of [x, r, g, b] points",
    "gradient_opacity": "list of [magnitude, a] points",
    "blend": "composite, mip, minip, average, additive or iso",
    "iso": "iso value(s) for blend iso",
    "interpolation": "linear, nearest or smooth (label fields)",
    "classify_first": "true/false (default true for labels)",
    "shade": "true/false",
    "ambient": "number", "diffuse": "number", "specular": "number", "specular_power": "number",
    "opacity_unit_distance": "number",
    "crop": "index box [[i0, i1], [j0, j1], [k0, k1]]",
    "clip_planes": "list of [ox, oy, oz, nx, ny, nz] world planes for this volume",
    "transform": "4x4 row-major affine world_from_volume, on top of the file's geometry",
    "mask": '{"volume": index or name, "show": [ids]} or {"volume": ..., "hide": [ids]}',
    "visible": "true/false (a hidden volume can still mask)",
}
CAMERA_KEYS = {"azimuth", "elevation", "roll", "zoom", "dolly", "parallel", "position", "focal_point", "view_up",
               "view_angle", "parallel_scale"}


class SceneError(VoxrayError):
    """A scene file (or dict) is malformed; the message names the file and the key."""


def parse_scene_text(text: str, *, format: str = "json", source: str = "scene") -> Any:
    """The decoded contents of a scene file (JSON, or TOML with ``format="toml"``), not yet
    checked: the one reader of scene-file text, for :meth:`Scene.load` and the viewer.

    Raises
    ------
    SceneError
        Not valid JSON/TOML (naming ``source``, the line and the column), or TOML before
        Python 3.11.

    Examples
    --------
    >>> parse_scene_text('{"volumes": []}')
    {'volumes': []}
    >>> parse_scene_text('{"volumes": [}', source="x.json")
    Traceback (most recent call last):
    ...
    voxray.scene.SceneError: x.json: not valid JSON: Expecting value at line 1, column 14
    """
    fmt = str(format).lower()
    if fmt not in ("json", "toml"):
        raise SceneError(f"{source}: scene format {format!r}; choose 'json' or 'toml'")
    if fmt == "toml":
        try:
            import tomllib  # Python 3.11+
        except ModuleNotFoundError:  # pragma: no cover - older Pythons
            raise SceneError(f"{source}: TOML scene files need Python 3.11 or later; use JSON") from None
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{source}: not valid TOML: {exc}") from None
        except RecursionError:
            raise SceneError(f"{source}: the TOML nests too deeply to be a scene file") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{source}: not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}") from None
    except RecursionError:
        raise SceneError(f"{source}: the JSON nests too deeply to be a scene file") from None


def _unknown(where: str, key: str, allowed: Any) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else f"; allowed: {', '.join(sorted(allowed))}"
    return f"{where}{key}: unknown key{hint}"


class Scene:
    """Layers and a view: what one image (or one viewer session) shows.

    Parameters
    ----------
    layers : sequence of Layer or Volume
        The volumes, each with its own transfer functions, blend mode and transform.
    overlap : {"mix", "over"}
        How overlapping composite layers combine (see :func:`voxray.render`).
    camera : Camera, optional
        Used as given; otherwise VTK's reset camera on the union of the layers' bounds, then
        ``azimuth``, ``elevation``, ``roll``, ``zoom``, ``dolly``.
    size : (width, height)
    background : (r, g, b) or None
    sample_distance : float, optional
    clip_planes : iterable of (origin, normal)
        World planes for every layer.
    world_crop : (x0, x1, y0, y1, z0, z1), optional

    Examples
    --------
    >>> import numpy as np, voxray
    >>> vol = voxray.Volume(np.random.default_rng(1).random((16, 16, 16), dtype=np.float32))
    >>> scene = voxray.Scene([voxray.Layer(vol, cmap="gray"), voxray.Layer(vol, cmap="magma",
    ...                       transform=[[1, 0, 0, 8], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])],
    ...                      azimuth=30, size=(48, 48))
    >>> np.asarray(scene.render()).shape
    (48, 48, 4)
    """

    def __init__(
        self,
        layers: Sequence[Union[Layer, Volume]],
        *,
        overlap: str = "mix",
        camera: Optional[Camera] = None,
        azimuth: float = 0.0,
        elevation: float = 0.0,
        roll: float = 0.0,
        zoom: float = 1.0,
        dolly: float = 1.0,
        parallel: bool = False,
        size: Tuple[int, int] = (512, 512),
        background: Optional[Sequence[float]] = (0.0, 0.0, 0.0),
        sample_distance: Optional[float] = None,
        clip_planes: Sequence[Any] = (),
        world_crop: Any = None,
        backend: str = "auto",
        lighting: Any = "headlight",
        lights: Any = None,
    ):
        if isinstance(layers, (Layer, Volume)):
            layers = [layers]
        items = list(layers)
        if not items:
            raise SceneError("a scene needs at least one volume")
        self.layers: List[Layer] = [item if isinstance(item, Layer) else Layer(item) for item in items]
        if overlap not in ("mix", "over"):
            raise SceneError(f"overlap={overlap!r}; choose 'mix' or 'over'")
        self.overlap = overlap
        self.camera = camera
        self.view = dict(azimuth=float(azimuth), elevation=float(elevation), roll=float(roll), zoom=float(zoom),
                         dolly=float(dolly), parallel=bool(parallel))
        self.size = (int(size[0]), int(size[1]))
        self.background = None if background is None else tuple(float(c) for c in background)
        self.sample_distance = sample_distance
        self.clip_planes = _planes(clip_planes)
        self.world_crop = _box(world_crop, "world_crop", "(x0, x1, y0, y1, z0, z1) in world coordinates")
        if backend not in BACKENDS:
            raise SceneError(f"backend={backend!r}; choose one of {', '.join(BACKENDS)}")
        self.backend = backend
        from .lighting import parse_lighting, parse_lights

        try:
            parse_lighting(lighting)
            self.lights = parse_lights(lights)
        except VoxrayError as exc:
            raise SceneError(str(exc)) from None
        self.lighting = lighting
        # The dict this scene was read from, kept for saving it back (see Scene.to_dict).
        self._spec: Optional[Dict[str, Any]] = None
        self._base: Optional[Path] = None

    def render(self, *, camera: Optional[Camera] = None, azimuth: Optional[float] = None, elevation: Optional[float] = None,
               roll: Optional[float] = None, zoom: Optional[float] = None, dolly: Optional[float] = None,
               size: Optional[Tuple[int, int]] = None, background: Any = "scene", threads: Optional[int] = None,
               empty_space_skipping: bool = True, simd: bool = True, preview: int = 1, backend: Optional[str] = None,
               cancel: Optional[CancelToken] = None) -> Image:
        """Renders the scene; keywords override the scene's view for this image only.

        Examples
        --------
        >>> import numpy as np, voxray
        >>> vol = voxray.Volume(np.ones((8, 8, 8), np.float32))
        >>> np.asarray(voxray.Scene([vol], size=(16, 16)).render(azimuth=90)).shape
        (16, 16, 4)
        """
        view = dict(self.view)
        for key, value in (("azimuth", azimuth), ("elevation", elevation), ("roll", roll), ("zoom", zoom), ("dolly", dolly)):
            if value is not None:
                view[key] = float(value)
        parallel = view.pop("parallel")
        cam = camera if camera is not None else self.camera
        if camera is not None:
            view = dict(azimuth=azimuth or 0.0, elevation=elevation or 0.0, roll=roll or 0.0, zoom=zoom or 1.0,
                        dolly=dolly or 1.0)
        return render_layers(
            self.layers, camera=cam, parallel=parallel, size=size or self.size,
            background=self.background if isinstance(background, str) and background == "scene" else background,
            threads=threads, empty_space_skipping=empty_space_skipping, simd=simd, overlap=self.overlap,
            world_crop=self.world_crop, sample_distance=self.sample_distance, clip_planes=self.clip_planes,
            preview=preview, backend=backend or self.backend, cancel=cancel, lighting=self.lighting,
            lights=self.lights, **view,
        )

    def path_tracer(self, *, size: Optional[Tuple[int, int]] = None, spp: Optional[int] = None,
                    threads: Optional[int] = None) -> "PathTracer":
        """A :class:`voxray.pathtrace.PathTracer` of this scene's view with its lights, to add
        samples pass by pass (what the viewer accumulates while the camera is still).

        The scene's ``lighting`` must be ``"path"``. After ``n`` samples its image is the same
        pixels as :meth:`render` with ``spp=n`` (the samples depend on the pixel, the sample
        index and the seed only). ``size`` overrides the scene's size, ``spp`` its
        ``lighting.spp`` (the total that :meth:`PathTracer.passes` stops at).

        Examples
        --------
        >>> import numpy as np, voxray
        >>> vol = voxray.Volume(np.ones((8, 8, 8), np.float32))
        >>> scene = voxray.Scene([voxray.Layer(vol, opacity=[(0, 0.5)])], size=(16, 16), lighting="path",
        ...                      lights=[{"kind": "directional", "direction": [0, 0, -1]}])
        >>> tracer = scene.path_tracer(spp=2)
        >>> [img.samples for img in tracer.passes()]
        [1, 2]
        """
        import dataclasses

        from .lighting import parse_lighting
        from .pathtrace import PathTracer

        mode, options = parse_lighting(self.lighting)
        if mode != "path":
            raise SceneError(f"lighting={self.lighting!r}: a path tracer needs lighting 'path'")
        if spp is not None:
            options = dataclasses.replace(options, spp=spp)
        width, height = _size(size or self.size)
        view = dict(self.view)
        parallel = view.pop("parallel")
        camera = frame_camera(self.layers, self.camera, (width, height), parallel=parallel, **view)
        return PathTracer(self.layers, settings=options, lights=self.lights, camera=camera, size=(width, height),
                          background=self.background, clip_planes=self.clip_planes, world_crop=self.world_crop,
                          overlap=self.overlap, threads=threads, backend=self.backend)

    @property
    def bounds(self) -> Tuple[float, ...]:
        """World bounds of the union of the visible layers."""
        return scene_bounds(self.layers)

    # --- the scene file -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], *, base_dir: Optional[PathLike] = None,
                  source: str = "scene") -> "Scene":
        """Builds a scene from the scene-file schema; relative paths resolve against ``base_dir``.

        Examples
        --------
        >>> import voxray
        >>> scene = voxray.Scene.from_dict({"volumes": [{"path": "frogtissue.mhd", "labels": "colorfile.txt"}]},
        ...                                base_dir="examples/data")
        >>> scene
        Scene(1 layers, overlap='mix', size=512x512)
        """
        return _SceneReader(source, Path(base_dir) if base_dir is not None else Path.cwd()).scene(spec)

    @classmethod
    def load(cls, path: PathLike) -> "Scene":
        """Reads a scene file (JSON, or TOML by the ``.toml`` extension).

        Examples
        --------
        >>> import voxray
        >>> import os, tempfile
        >>> scene = voxray.Scene.load("examples/scenes/ct_labels.json")
        >>> scene.size = (64, 64)
        >>> scene.render().save(os.path.join(tempfile.mkdtemp(), "out.png"))
        """
        path = Path(path)
        try:
            problem = input_problem(str(path), "scene file")
            if problem is not None:
                raise SceneError(f"{path}: {problem}")
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise SceneError(f"{path}: no such scene file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError(f"{path}: cannot read the scene file ({exc})") from None
        spec = parse_scene_text(text, format="toml" if path.suffix.lower() == ".toml" else "json", source=str(path))
        scene = cls.from_dict(spec, base_dir=path.parent, source=str(path))
        return scene

    def to_dict(self) -> Dict[str, Any]:
        """The scene-file dict this scene was read from (paths as written); scenes built in
        Python have no file paths and cannot be saved this way.

        Examples
        --------
        >>> import voxray
        >>> voxray.Scene.load("examples/scenes/ct_labels.json").to_dict()["overlap"]
        'mix'
        """
        if self._spec is None:
            raise SceneError("this scene was built from in-memory volumes; only scenes read from a file can be saved")
        return json.loads(json.dumps(self._spec))

    def save(self, path: PathLike) -> None:
        """Writes :meth:`to_dict` as JSON. Relative paths are rewritten relative to the new file's
        folder when it is not the original scene's, so the saved file finds the same volumes."""
        data = self.to_dict()
        path = Path(path)
        if path.suffix.lower() == ".toml":
            raise SceneError(f"{path}: scenes are saved as JSON; use a .json file name")
        folder = path.absolute().parent
        if self._base is not None and self._base.absolute().resolve() != folder.resolve():
            for volume in data.get("volumes", []):
                for key in ("path", "labels"):
                    value = volume.get(key) if isinstance(volume, dict) else None
                    if isinstance(value, str) and value and not Path(value).is_absolute():
                        target = self._base.absolute() / value
                        try:
                            volume[key] = Path(os.path.relpath(target, folder)).as_posix()
                        except ValueError:  # another drive (Windows): no relative path exists
                            volume[key] = str(target)
        write_text(path, json.dumps(data, indent=2) + "\n")

    def __repr__(self) -> str:
        return f"Scene({len(self.layers)} layers, overlap={self.overlap!r}, size={self.size[0]}x{self.size[1]})"


def load_scene(path: PathLike) -> Scene:
    """Reads a scene file; see :meth:`Scene.load`."""
    return Scene.load(path)


def scene_volume(path: PathLike) -> Volume:
    """The volume a scene file's ``path`` names: :func:`voxray.read` of a file, or, for a Zarr /
    OME-Zarr store, the proxy of :func:`voxray.open` (the store is drawn frame by frame from the
    level and the bricks in view, never read whole: :meth:`voxray.multiscale.Multiscale.proxy`)."""
    from .multiscale import is_zarr
    from .multiscale import open as open_lazy
    from .volume import read

    if is_zarr(path):
        return open_lazy(path).proxy()
    return read(path)


class _SceneReader:
    """Validates a scene dict key by key, naming ``source: volumes[n].key`` in every error."""

    def __init__(self, source: str, base: Path):
        self.source = source
        self.base = base
        self._volumes: Dict[Path, Volume] = {}

    def fail(self, where: str, message: str) -> SceneError:
        return SceneError(f"{self.source}: {where}: {message}")

    def number(self, where: str, value: Any, *, positive: bool = False, minimum: Optional[float] = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"{value!r} must be a number")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(where, f"{value!r} must be finite")
        if positive and v <= 0:
            raise self.fail(where, f"{value!r} must be > 0")
        if minimum is not None and v < minimum:
            raise self.fail(where, f"{value!r} must be >= {minimum}")
        return v

    def numbers(self, where: str, value: Any, n: Optional[int] = None) -> List[float]:
        if not isinstance(value, (list, tuple)):
            raise self.fail(where, f"{value!r} must be a list of numbers")
        out = [self.number(f"{where}[{i}]", v) for i, v in enumerate(value)]
        if n is not None and len(out) != n:
            raise self.fail(where, f"needs {n} numbers, got {len(out)}")
        return out

    def boolean(self, where: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f"{value!r} must be true or false")
        return value

    def text(self, where: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(where, f"{value!r} must be a non-empty string")
        return value

    def points(self, where: str, value: Any, width: int) -> List[List[float]]:
        if not isinstance(value, list) or not value:
            raise self.fail(where, f"must be a non-empty list of points, got {value!r}")
        out = []
        for i, p in enumerate(value):
            row = self.numbers(f"{where}[{i}]", p)
            if len(row) not in (width, width + 2):
                raise self.fail(f"{where}[{i}]",
                                f"a point has {width} numbers (or {width + 2} with midpoint, sharpness), got {len(row)}")
            out.append(row)
        return out

    def path(self, where: str, value: Any) -> Path:
        p = Path(self.text(where, value))
        if not p.is_absolute():
            p = self.base / p
        if not p.exists():
            raise self.fail(where, f"{p}: no such file or directory")
        return p

    def scene(self, spec: Any) -> Scene:
        if not isinstance(spec, Mapping):
            raise SceneError(f"{self.source}: a scene is a JSON object with a 'volumes' list, got {type(spec).__name__}")
        for key in spec:
            if key not in TOP_KEYS:
                raise SceneError(f"{self.source}: " + _unknown("", key, TOP_KEYS))
        if "volumes" not in spec:
            raise self.fail("volumes", "missing: a scene needs a list of volumes")
        volumes = spec["volumes"]
        if not isinstance(volumes, list):
            raise self.fail("volumes", f"must be a list of volume objects, got {type(volumes).__name__}")
        if not volumes:
            raise self.fail("volumes", "is empty: a scene needs at least one volume")
        names: Dict[str, int] = {}
        for n, v in enumerate(volumes):
            if isinstance(v, Mapping) and "name" in v:
                name = self.text(f"volumes[{n}].name", v["name"])
                if name in names:
                    raise self.fail(f"volumes[{n}].name", f"{name!r} is also the name of volumes[{names[name]}]")
                names[name] = n
        layers: List[Layer] = []
        pending_masks: List[Tuple[int, Mapping[str, Any]]] = []
        for n, v in enumerate(volumes):
            layer, mask = self.layer(n, v)
            layers.append(layer)
            if mask is not None:
                pending_masks.append((n, mask))
        for n, m in pending_masks:
            layers[n].mask = self.mask(n, m, layers, names)
            # Check the mask now (indices, self-reference) so that nothing fails half-way later.
            try:
                layers[n]._core_layer(layers, n)
            except VoxrayError as exc:
                raise self.fail(f"volumes[{n}].mask", str(exc)) from None
        kwargs: Dict[str, Any] = {}
        if "overlap" in spec:
            if spec["overlap"] not in ("mix", "over"):
                raise self.fail("overlap", f"{spec['overlap']!r}; choose 'mix' or 'over'")
            kwargs["overlap"] = spec["overlap"]
        if "size" in spec:
            size = self.numbers("size", spec["size"], 2)
            if any(s < 1 or s > MAX_IMAGE_SIDE or not float(s).is_integer() for s in size):
                raise self.fail("size", f"{spec['size']!r} must be two positive whole numbers [width, height], "
                                        f"at most {MAX_IMAGE_SIDE}")
            kwargs["size"] = (int(size[0]), int(size[1]))
        if "background" in spec:
            bg = spec["background"]
            if bg is not None:
                rgb = self.numbers("background", bg, 3)
                if any(not 0 <= c <= 1 for c in rgb):
                    raise self.fail("background", f"{bg!r}: each channel must lie in [0, 1]")
                bg = tuple(rgb)
            kwargs["background"] = bg
        if "sample_distance" in spec:
            kwargs["sample_distance"] = self.number("sample_distance", spec["sample_distance"], positive=True)
        if "clip_planes" in spec:
            kwargs["clip_planes"] = self.planes("clip_planes", spec["clip_planes"])
        if "crop" in spec:
            box = self.numbers("crop", spec["crop"], 6)
            if any(box[2 * a] > box[2 * a + 1] for a in range(3)):
                raise self.fail("crop", f"{spec['crop']!r} must be [x0, x1, y0, y1, z0, z1] with each min <= max")
            kwargs["world_crop"] = box
        for key in ("lighting", "lights"):
            if key in spec:
                kwargs[key] = spec[key]
        if "backend" in spec:
            if spec["backend"] not in BACKENDS:
                raise self.fail("backend", f"{spec['backend']!r}; choose one of {', '.join(BACKENDS)}")
            kwargs["backend"] = spec["backend"]
        if "description" in spec and not isinstance(spec["description"], str):
            raise self.fail("description", "must be a string")
        kwargs.update(self.camera(spec.get("camera", {})))
        scene = Scene(layers, **kwargs)
        scene._spec = json.loads(json.dumps(spec))
        scene._base = self.base.absolute()  # absolute: save() may run from another working directory
        return scene

    def planes(self, where: str, value: Any) -> List[List[float]]:
        if not isinstance(value, list):
            raise self.fail(where, "must be a list of [ox, oy, oz, nx, ny, nz] planes")
        out = []
        for i, p in enumerate(value):
            row = self.numbers(f"{where}[{i}]", p, 6)
            if row[3] == row[4] == row[5] == 0:
                raise self.fail(f"{where}[{i}]", "has a zero normal")
            out.append(row)
        return out

    def camera(self, spec: Any) -> Dict[str, Any]:
        if not isinstance(spec, Mapping):
            raise self.fail("camera", f"must be an object, got {type(spec).__name__}")
        for key in spec:
            if key not in CAMERA_KEYS:
                raise SceneError(f"{self.source}: " + _unknown("camera.", key, CAMERA_KEYS))
        out: Dict[str, Any] = {}
        for key in ("azimuth", "elevation", "roll"):
            if key in spec:
                out[key] = self.number(f"camera.{key}", spec[key])
        for key in ("zoom", "dolly"):
            if key in spec:
                out[key] = self.number(f"camera.{key}", spec[key], positive=True)
        if "parallel" in spec:
            out["parallel"] = self.boolean("camera.parallel", spec["parallel"])
        explicit = {"position", "focal_point"} & set(spec)
        if explicit:
            if explicit != {"position", "focal_point"}:
                raise self.fail("camera", "give both position and focal_point (or neither, for VTK's reset camera)")
            cam = Camera(
                position=self.numbers("camera.position", spec["position"], 3),
                focal_point=self.numbers("camera.focal_point", spec["focal_point"], 3),
                view_up=self.numbers("camera.view_up", spec.get("view_up", [0, 1, 0]), 3),
                view_angle=self.number("camera.view_angle", spec.get("view_angle", 30.0), positive=True),
                parallel_projection=out.pop("parallel", False),
                parallel_scale=self.number("camera.parallel_scale", spec.get("parallel_scale", 1.0), positive=True),
            )
            try:
                cam.validate()
            except VoxrayError as exc:
                raise self.fail("camera", str(exc)) from None
            out["camera"] = cam
        else:
            for key in ("view_up", "view_angle", "parallel_scale"):
                if key in spec:
                    raise self.fail(f"camera.{key}", "needs an explicit position and focal_point")
        return out

    def volume(self, where: str, value: Any) -> Volume:
        path = self.path(where, value).resolve()
        # Layers that name the same file share one volume (voxels are read once, never copied).
        if path not in self._volumes:
            try:
                self._volumes[path] = scene_volume(path)
            except VoxrayError as exc:
                raise self.fail(where, str(exc)) from None
        return self._volumes[path]

    def layer(self, n: int, spec: Any) -> Tuple[Layer, Optional[Mapping[str, Any]]]:
        at = f"volumes[{n}]"
        if not isinstance(spec, Mapping):
            raise self.fail(at, f"must be an object with at least a 'path', got {type(spec).__name__}")
        for key in spec:
            if key not in VOLUME_KEYS:
                raise SceneError(f"{self.source}: " + _unknown(f"{at}.", key, VOLUME_KEYS))
        if "path" not in spec:
            raise self.fail(f"{at}.path", "missing: every volume needs a file")
        volume = self.volume(f"{at}.path", spec["path"])
        kw: Dict[str, Any] = {}
        if "labels" in spec:
            for key in ("cmap", "range", "color", "opacity", "preset"):
                if key in spec:
                    raise self.fail(f"{at}.{key}", "a label volume is coloured by its 'labels' table; remove one of them")
            kw["labels"] = self.label_table(at, spec, volume)
            if "label_overrides" in spec:
                kw["labels"] = self.label_overrides(f"{at}.label_overrides", spec["label_overrides"], kw["labels"])
        elif "label_opacity" in spec or "label_background" in spec or "label_overrides" in spec:
            key = next(k for k in ("label_opacity", "label_background", "label_overrides") if k in spec)
            raise self.fail(f"{at}.{key}", "only applies with a 'labels' table")
        if "preset" in spec:
            for key in ("cmap", "color", "opacity", "gradient_opacity"):
                if key in spec:
                    raise self.fail(f"{at}.{key}", "the preset sets the transfer functions; remove one of them")
            from .presets import preset

            try:
                p = preset(self.text(f"{at}.preset", spec["preset"]))
                rng = self.numbers(f"{at}.range", spec["range"], 2) if "range" in spec else None
                if rng is None and getattr(p, "units", None) == "normalized":
                    rng = list(volume.range)  # presets in relative units span the data range
                kw.update(p.render_kwargs(range=rng))
            except VoxrayError as exc:
                raise self.fail(f"{at}.preset", str(exc)) from None
        else:
            if "cmap" in spec:
                kw["cmap"] = self.text(f"{at}.cmap", spec["cmap"])
            if "range" in spec:
                lo, hi = self.numbers(f"{at}.range", spec["range"], 2)
                if not lo < hi:
                    raise self.fail(f"{at}.range", f"[{lo}, {hi}] needs lo < hi")
                kw["range"] = (lo, hi)
            if "color" in spec:
                kw["color"] = ColorTF(self.points(f"{at}.color", spec["color"], 4))
            if "opacity" in spec:
                op = spec["opacity"]
                if isinstance(op, list):
                    kw["opacity"] = OpacityTF(self.points(f"{at}.opacity", op, 2))
                else:
                    top = self.number(f"{at}.opacity", op)
                    if not 0 <= top <= 1:
                        raise self.fail(f"{at}.opacity", f"{op!r} must lie in [0, 1]")
                    lo, hi = kw.get("range", volume.range)
                    if hi <= lo:
                        hi = lo + 1.0
                    kw["opacity"] = OpacityTF.ramp(lo, hi, hi_opacity=top)
            if "gradient_opacity" in spec:
                kw["gradient_opacity"] = OpacityTF(self.points(f"{at}.gradient_opacity", spec["gradient_opacity"], 2))
        if "blend" in spec:
            if spec["blend"] not in BLEND_MODES:
                raise self.fail(f"{at}.blend", f"{spec['blend']!r}; choose one of {', '.join(BLEND_MODES)}")
            kw["blend"] = spec["blend"]
        if "iso" in spec:
            iso = spec["iso"]
            kw["iso"] = self.numbers(f"{at}.iso", iso) if isinstance(iso, list) else self.number(f"{at}.iso", iso)
        if "interpolation" in spec:
            if spec["interpolation"] not in ("linear", "nearest", "smooth"):
                raise self.fail(f"{at}.interpolation",
                                f"{spec['interpolation']!r}; choose 'linear', 'nearest' or 'smooth' (labels)")
            kw["interpolation"] = spec["interpolation"]
        for key in ("classify_first", "shade", "visible"):
            if key in spec:
                kw[key] = self.boolean(f"{at}.{key}", spec[key])
        for key in ("ambient", "diffuse", "specular", "specular_power"):
            if key in spec:
                kw[key] = self.number(f"{at}.{key}", spec[key], minimum=0.0)
        if "opacity_unit_distance" in spec:
            kw["opacity_unit_distance"] = self.number(f"{at}.opacity_unit_distance", spec["opacity_unit_distance"], positive=True)
        if "crop" in spec:
            c = spec["crop"]
            flat = [x for row in c for x in (row if isinstance(row, list) else [row])] if isinstance(c, list) else c
            box = self.numbers(f"{at}.crop", flat, 6)
            if any(box[2 * a] > box[2 * a + 1] for a in range(3)):
                raise self.fail(f"{at}.crop", f"{c!r} must be [[i0, i1], [j0, j1], [k0, k1]] with each min <= max")
            kw["crop"] = box
        if "clip_planes" in spec:
            kw["clip_planes"] = self.planes(f"{at}.clip_planes", spec["clip_planes"])
        if "transform" in spec:
            t = spec["transform"]
            if not (isinstance(t, list) and len(t) == 4 and all(isinstance(r, list) for r in t)):
                raise self.fail(f"{at}.transform", "must be a 4x4 row-major matrix (a list of 4 rows of 4 numbers)")
            rows = [self.numbers(f"{at}.transform[{i}]", r, 4) for i, r in enumerate(t)]
            try:
                kw["transform"] = _transform(rows)
            except VoxrayError as exc:
                raise self.fail(f"{at}.transform", str(exc).removeprefix("transform ")) from None
        if "name" in spec:
            kw["name"] = spec["name"]
        mask = spec.get("mask")
        if mask is not None and not isinstance(mask, Mapping):
            raise self.fail(f"{at}.mask", f'must be {VOLUME_KEYS["mask"]}')
        try:
            layer = Layer(volume, **kw)
        except VoxrayError as exc:
            raise self.fail(at, str(exc)) from None
        return layer, mask

    def label_table(self, at: str, spec: Mapping[str, Any], volume: Volume) -> LabelTable:
        path = self.path(f"{at}.labels", spec["labels"])
        opacity = self.number(f"{at}.label_opacity", spec.get("label_opacity", 1.0))
        if not 0 <= opacity <= 1:
            raise self.fail(f"{at}.label_opacity", f"{opacity} must lie in [0, 1]")
        background = spec.get("label_background", 0)
        if background is not None and (isinstance(background, bool) or not isinstance(background, int)):
            raise self.fail(f"{at}.label_background", f"{background!r} must be an integer label id or null")
        try:
            table = LabelTable.from_file(path, opacity=opacity, background=background)
            check_labels_fit(volume, table, table_name=path.name)
        except VoxrayError as exc:
            raise self.fail(f"{at}.labels", str(exc)) from None
        return table

    def label_overrides(self, at: str, spec: Any, table: LabelTable) -> LabelTable:
        """A copy of ``table`` with per-label colour, opacity and visibility edits (the viewer's label
        table); an id missing from the table is added with its fallback colour first."""
        if not isinstance(spec, Mapping):
            raise self.fail(at, 'must be an object {"<label id>": {"color": [r, g, b], "opacity": a, "visible": bool}}')
        table = table.copy()
        for key, edit in spec.items():
            where = f"{at}.{key}"
            try:
                label = int(str(key).strip())
            except ValueError:
                raise self.fail(where, f"{key!r} is not an integer label id") from None
            if not isinstance(edit, Mapping):
                raise self.fail(where, 'must be an object with "color", "opacity" and/or "visible"')
            for k in edit:
                if k not in ("color", "opacity", "visible"):
                    raise SceneError(f"{self.source}: " + _unknown(f"{where}.", k, ("color", "opacity", "visible")))
            if label not in table._colors:
                table._colors[label] = LabelTable.fallback_color(label)
                table._opacity[label] = table.default_opacity
                table._visible[label] = True
            if "color" in edit:
                rgb = self.numbers(f"{where}.color", edit["color"], 3)
                if any(not 0 <= c <= 1 for c in rgb):
                    raise self.fail(f"{where}.color", f"{edit['color']!r}: each channel must lie in [0, 1]")
                table.set_color(label, rgb)
            if "opacity" in edit:
                a = self.number(f"{where}.opacity", edit["opacity"])
                if not 0 <= a <= 1:
                    raise self.fail(f"{where}.opacity", f"{a} must lie in [0, 1]")
                table.set_opacity(label, a)
            if "visible" in edit:
                if self.boolean(f"{where}.visible", edit["visible"]):
                    table.show(label)
                else:
                    table.hide(label)
        return table

    def mask(self, n: int, spec: Mapping[str, Any], layers: List[Layer], names: Dict[str, int]) -> Mask:
        at = f"volumes[{n}].mask"
        for key in spec:
            if key not in ("volume", "show", "hide"):
                raise SceneError(f"{self.source}: " + _unknown(f"{at}.", key, ("volume", "show", "hide")))
        if "volume" not in spec:
            raise self.fail(f"{at}.volume", "missing: the index or name of the label volume")
        ref = spec["volume"]
        if isinstance(ref, str):
            if ref not in names:
                raise self.fail(f"{at}.volume", f"no volume is named {ref!r} (names: {', '.join(names) or 'none'})")
            index = names[ref]
        elif isinstance(ref, int) and not isinstance(ref, bool):
            if not 0 <= ref < len(layers):
                raise self.fail(f"{at}.volume", f"{ref} is not a volume index (0..{len(layers) - 1})")
            index = ref
        else:
            raise self.fail(f"{at}.volume", f"{ref!r} must be a volume index or name")
        if index == n:
            raise self.fail(f"{at}.volume", "a volume cannot mask itself")
        if ("show" in spec) == ("hide" in spec):
            raise self.fail(at, "give exactly one of 'show' or 'hide' (a list of label ids)")
        key = "show" if "show" in spec else "hide"
        ids = spec[key]
        if not isinstance(ids, list) or not ids or not all(isinstance(i, int) and not isinstance(i, bool) for i in ids):
            raise self.fail(f"{at}.{key}", f"{ids!r} must be a non-empty list of integer label ids")
        return Mask(layers[index], **{key: ids})
