"""Lights and lighting models: the ``lighting=`` and ``lights=`` options of :func:`voxray.render`.

``lighting`` chooses the model:

- ``"headlight"`` (the default): VTK's GPU default light, a white headlight with Phong shading.
- ``"shadows"``: each light of ``lights`` (directional or point) shades every sample with
  Phong's diffuse and specular terms, attenuated by the transmittance of a shadow ray towards
  the light (single scattering); options in :class:`Shadows`.
- ``"ao"``: the headlight with ambient occlusion: the ambient and diffuse terms scaled by how
  open each sample's neighbourhood is; options in :class:`AmbientOcclusion`.
- ``"path"``: progressive Monte Carlo path tracing; options in :class:`PathTracing`.

It is given as the name, as an options object (``Shadows(reach=0.5)``), or as a dictionary
with the name under ``"mode"`` and the options beside it (``{"mode": "ao", "radius": 4.0}``,
the form scene files use). Positions and directions are in world units (after the volume's
spacing, origin and direction); colours are linear RGB in [0, 1].

Examples
--------
>>> import voxray
>>> key = voxray.Light.directional((1.0, -1.0, -1.0), intensity=0.8)
>>> key.kind, key.direction
('directional', (1.0, -1.0, -1.0))
>>> mode, options = parse_lighting({"mode": "ao", "radius": 4.0})
>>> mode, options.radius, options.directions
('ao', 4.0, 12)
>>> parse_lighting("shadows")[1]
Shadows(step_factor=2.0, reach=1.0, ambient=True)
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np

from .errors import VoxrayError

__all__ = ["Light", "Shadows", "AmbientOcclusion", "PathTracing", "LIGHTING_MODES", "parse_lighting", "parse_lights"]

#: The lighting models, in the order the docs list them.
LIGHTING_MODES = ("headlight", "shadows", "ao", "path")

Vec3 = Tuple[float, float, float]


def _vec3(name: str, value: Any) -> Vec3:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise VoxrayError(f"{name}: {value!r} must be three numbers") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise VoxrayError(f"{name}: {value!r} must be three finite numbers")
    return (v[0], v[1], v[2])


def _color(value: Any) -> Vec3:
    c = _vec3("color", value)
    if min(c) < 0.0:
        raise VoxrayError(f"color: {value!r} must be >= 0 (linear RGB, 1 is full)")
    return c


def _intensity(value: Any) -> float:
    try:
        i = float(value)
    except (TypeError, ValueError):
        raise VoxrayError(f"intensity: {value!r} is not a number") from None
    if not (math.isfinite(i) and i >= 0.0):
        raise VoxrayError(f"intensity: {value!r} must be finite and >= 0")
    return i


@dataclass(frozen=True, eq=False)
class Light:
    """One light of a scene's rig; make it with :meth:`directional`, :meth:`point`, :meth:`area`
    or :meth:`environment`.

    Attributes
    ----------
    kind : str
        ``"directional"``, ``"point"``, ``"area"`` or ``"environment"``.
    color : tuple of 3 floats
        Linear RGB (not used by environment lights, whose image gives the colour).
    intensity : float
        Multiplies the colour.
    direction : tuple of 3 floats or None
        A directional light's direction of travel (VTK's ``focal_point - position``).
    position : tuple of 3 floats or None
        A point light's position, an area light's centre.
    u, v : tuple of 3 floats or None
        An area light's edges; it emits towards ``u x v``.
    image : numpy.ndarray or None
        An environment light's equirectangular image, float32 ``(height, width, 3)`` linear RGB,
        row 0 looking up (+z), column 0 towards +x.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> voxray.Light.point((0.0, 0.0, 50.0), color=(1.0, 0.9, 0.8)).position
    (0.0, 0.0, 50.0)
    >>> sky = voxray.Light.environment(np.ones((8, 16, 3)), intensity=0.5)
    >>> sky.image.shape, sky.intensity
    ((8, 16, 3), 0.5)
    """

    kind: str
    color: Vec3 = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    direction: Optional[Vec3] = None
    position: Optional[Vec3] = None
    u: Optional[Vec3] = None
    v: Optional[Vec3] = None
    image: Optional[np.ndarray] = field(default=None, repr=False)

    @classmethod
    def directional(cls, direction: Sequence[float], *, color: Sequence[float] = (1.0, 1.0, 1.0),
                    intensity: float = 1.0) -> "Light":
        """A parallel light travelling along ``direction`` (from the light into the scene).

        Parameters
        ----------
        direction : 3 floats
            World direction of travel, any length but zero (VTK's ``focal_point - position``).
        color : 3 floats, optional
            Linear RGB, default white.
        intensity : float, optional
            Multiplies the colour (VTK's ``SetIntensity``), default 1.

        Examples
        --------
        >>> Light.directional((0, 0, -1)).direction
        (0.0, 0.0, -1.0)
        """
        d = _vec3("direction", direction)
        if d == (0.0, 0.0, 0.0):
            raise VoxrayError("direction: (0, 0, 0) has no direction")
        return cls("directional", _color(color), _intensity(intensity), direction=d)

    @classmethod
    def point(cls, position: Sequence[float], *, color: Sequence[float] = (1.0, 1.0, 1.0),
              intensity: float = 1.0) -> "Light":
        """A light at ``position`` shining every way, not attenuated by distance (VTK's positional
        light with its default attenuation).

        Examples
        --------
        >>> Light.point((10, 0, 0), intensity=2).intensity
        2.0
        """
        return cls("point", _color(color), _intensity(intensity), position=_vec3("position", position))

    @classmethod
    def area(cls, position: Sequence[float], u: Sequence[float], v: Sequence[float], *,
             color: Sequence[float] = (1.0, 1.0, 1.0), intensity: float = 1.0) -> "Light":
        """A one-sided rectangle centred at ``position`` with edges ``u`` and ``v``, emitting
        towards ``u x v`` (used by ``lighting="path"``).

        Examples
        --------
        >>> Light.area((0, 0, 10), (2, 0, 0), (0, 2, 0)).u
        (2.0, 0.0, 0.0)
        """
        uu, vv = _vec3("u", u), _vec3("v", v)
        if not np.any(np.cross(uu, vv)):
            raise VoxrayError(f"u: {uu} and v: {vv} span no area (zero or parallel edges)")
        return cls("area", _color(color), _intensity(intensity), position=_vec3("position", position), u=uu, v=vv)

    @classmethod
    def environment(cls, image_or_path: Union[np.ndarray, str, "os.PathLike[str]"], *,
                    intensity: float = 1.0) -> "Light":
        """Light from every direction, from an equirectangular image (used by ``lighting="path"``).

        Parameters
        ----------
        image_or_path : array (height, width, 3 or 4) or path
            Linear RGB (an alpha channel is dropped); a path is read with imageio (HDR, EXR where
            imageio's plugins read it, PNG, ...). 8- and 16-bit images are scaled to [0, 1] and
            taken as linear.
        intensity : float, optional
            Multiplies the image, default 1.

        Examples
        --------
        >>> Light.environment(np.zeros((4, 8, 4), np.uint8)).image.shape
        (4, 8, 3)
        """
        if isinstance(image_or_path, (str, os.PathLike)):
            import imageio.v3 as iio

            try:
                array = np.asarray(iio.imread(image_or_path))
            except Exception as e:  # imageio raises many kinds; name the file
                raise VoxrayError(f"environment: cannot read {os.fspath(image_or_path)!r}: {e}") from e
        else:
            array = np.asarray(image_or_path)
        if array.ndim == 2:
            array = np.repeat(array[:, :, None], 3, axis=2)
        if array.ndim != 3 or array.shape[2] not in (3, 4) or array.shape[0] < 1 or array.shape[1] < 1:
            raise VoxrayError(f"environment: image of shape {array.shape} must be (height, width, 3 or 4)")
        if np.issubdtype(array.dtype, np.integer):
            scale = float(np.iinfo(array.dtype).max)
            image = array[:, :, :3].astype(np.float32) / np.float32(scale)
        else:
            image = np.ascontiguousarray(array[:, :, :3], dtype=np.float32)
        if not np.all(np.isfinite(image)) or image.min() < 0:
            raise VoxrayError("environment: the image must be finite and >= 0")
        image.setflags(write=False)
        return cls("environment", (1.0, 1.0, 1.0), _intensity(intensity), image=image)

    def as_dict(self) -> Dict[str, Any]:
        """The light as a scene file writes it (an environment light as its image's shape only).

        Examples
        --------
        >>> Light.directional((0, 0, -1)).as_dict()
        {'kind': 'directional', 'direction': [0.0, 0.0, -1.0], 'color': [1.0, 1.0, 1.0], 'intensity': 1.0}
        """
        d: Dict[str, Any] = {"kind": self.kind}
        for name in ("direction", "position", "u", "v"):
            value = getattr(self, name)
            if value is not None:
                d[name] = list(value)
        if self.kind != "environment":
            d["color"] = list(self.color)
        d["intensity"] = self.intensity
        return d

    @classmethod
    def from_dict(cls, d: Any, *, where: str = "light") -> "Light":
        """The light a dictionary describes (``as_dict``'s keys; an environment light takes
        ``"image"``: a path).

        Examples
        --------
        >>> Light.from_dict({"kind": "point", "position": [0, 0, 9]}).position
        (0.0, 0.0, 9.0)
        """
        if isinstance(d, Light):
            return d
        if not isinstance(d, dict) or "kind" not in d:
            raise VoxrayError(f"{where}: {d!r} must be a voxray.Light or a dict with 'kind'")
        d = dict(d)
        kind = d.pop("kind")
        keys = {"directional": ("direction",), "point": ("position",), "area": ("position", "u", "v"),
                "environment": ("image",)}
        if kind not in keys:
            raise VoxrayError(f"{where}.kind: {kind!r} is not one of {', '.join(map(repr, keys))}")
        args = []
        for k in keys[kind]:
            if k not in d:
                raise VoxrayError(f"{where}: a {kind} light needs {k!r}")
            args.append(d.pop(k))
        allowed = {"intensity"} if kind == "environment" else {"color", "intensity"}
        extra = set(d) - allowed
        if extra:
            raise VoxrayError(f"{where}: unknown keys {sorted(extra)} for a {kind} light")
        try:
            return getattr(cls, kind)(*args, **d)
        except VoxrayError as e:
            raise VoxrayError(f"{where}.{e}") from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Light):
            return NotImplemented
        same_image = (self.image is None and other.image is None) or (
            self.image is not None and other.image is not None and np.array_equal(self.image, other.image))
        return same_image and self.as_dict() == other.as_dict()

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Shadows:
    """Options of ``lighting="shadows"`` (see docs/lighting.md for VTK's equivalents).

    Attributes
    ----------
    step_factor : float
        The shadow rays' sample step over the view's step, >= 1 (default 2: coarser, cheaper).
    reach : float
        How far a shadow ray goes, as a fraction of the scene's bounding-box diagonal, in (0, 1]
        (VTK's ``GlobalIlluminationReach``); 1: to the edge of the scene.
    ambient : bool
        Keep Phong's ambient term (unshadowed); False drops it, so unlit parts are black.

    Examples
    --------
    >>> Shadows(reach=0.5).reach
    0.5
    """

    step_factor: float = 2.0
    reach: float = 1.0
    ambient: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step_factor) and self.step_factor >= 1):
            raise VoxrayError(f"lighting.step_factor: {self.step_factor!r} must be finite and at least 1")
        if not (0 < self.reach <= 1):
            raise VoxrayError(f"lighting.reach: {self.reach!r} must be in (0, 1]")


@dataclass(frozen=True)
class AmbientOcclusion:
    """Options of ``lighting="ao"``.

    Attributes
    ----------
    radius : float or None
        How far occluders count, in world units; None: 8 view sample steps.
    directions : int
        How many directions (a fixed spherical Fibonacci set), 1 to 64 (default 12).
    steps : int
        Samples along each direction over the radius, 1 to 64 (default 4).
    strength : float
        How much occlusion is applied, in [0, 1]: the factor is ``1 - strength * (1 - V)`` for the
        visibility ``V``.

    Examples
    --------
    >>> AmbientOcclusion(radius=3.0, directions=6).directions
    6
    """

    radius: Optional[float] = None
    directions: int = 12
    steps: int = 4
    strength: float = 1.0

    def __post_init__(self) -> None:
        if self.radius is not None and not (math.isfinite(self.radius) and self.radius > 0):
            raise VoxrayError(f"lighting.radius: {self.radius!r} must be finite and > 0 (world units)")
        if not (isinstance(self.directions, int) and 1 <= self.directions <= 64):
            raise VoxrayError(f"lighting.directions: {self.directions!r} must be an integer 1 to 64")
        if not (isinstance(self.steps, int) and 1 <= self.steps <= 64):
            raise VoxrayError(f"lighting.steps: {self.steps!r} must be an integer 1 to 64")
        if not (0 <= self.strength <= 1):
            raise VoxrayError(f"lighting.strength: {self.strength!r} must be in [0, 1]")


@dataclass(frozen=True)
class PathTracing:
    """Options of ``lighting="path"`` (the path tracer's; see docs/pathtrace.md).

    Attributes
    ----------
    spp : int
        Samples per pixel.
    seed : int
        Seeds the random numbers: the same seed gives the same image.
    max_bounces : int
        Most scattering events along a path.
    anisotropy : float
        Henyey-Greenstein ``g`` in (-1, 1) (VTK's ``SetScatteringAnisotropy``).
    gradient_blend : float
        How strongly the gradient magnitude turns phase-function scattering into surface
        scattering (Kroes et al. 2012), in [0, 1].
    exposure : float
        Stops: the radiance is scaled by ``2 ** exposure`` before the tone map.
    tone_map : str
        ``"filmic"`` or ``"linear"`` (a clamp).
    aperture : float
        Thin-lens aperture radius in world units; 0: a pinhole.
    focus_distance : float or None
        Distance in focus, world units; None: the camera's focal point.

    Examples
    --------
    >>> PathTracing(spp=16).tone_map
    'filmic'
    """

    spp: int = 64
    seed: int = 0
    max_bounces: int = 4
    anisotropy: float = 0.0
    gradient_blend: float = 0.5
    exposure: float = 0.0
    tone_map: str = "filmic"
    aperture: float = 0.0
    focus_distance: Optional[float] = None

    def __post_init__(self) -> None:
        if not (isinstance(self.spp, int) and self.spp >= 1):
            raise VoxrayError(f"lighting.spp: {self.spp!r} must be an integer >= 1")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**64):
            raise VoxrayError(f"lighting.seed: {self.seed!r} must be an integer in [0, 2**64)")
        if not (isinstance(self.max_bounces, int) and self.max_bounces >= 0):
            raise VoxrayError(f"lighting.max_bounces: {self.max_bounces!r} must be an integer >= 0")
        if not (-1 < self.anisotropy < 1):
            raise VoxrayError(f"lighting.anisotropy: {self.anisotropy!r} must be in (-1, 1)")
        if not (0 <= self.gradient_blend <= 1):
            raise VoxrayError(f"lighting.gradient_blend: {self.gradient_blend!r} must be in [0, 1]")
        if not math.isfinite(self.exposure):
            raise VoxrayError(f"lighting.exposure: {self.exposure!r} is not finite")
        if self.tone_map not in ("filmic", "linear"):
            raise VoxrayError(f"lighting.tone_map: {self.tone_map!r} is not 'filmic' or 'linear'")
        if not (math.isfinite(self.aperture) and self.aperture >= 0):
            raise VoxrayError(f"lighting.aperture: {self.aperture!r} must be finite and >= 0")
        if self.focus_distance is not None and not (math.isfinite(self.focus_distance) and self.focus_distance > 0):
            raise VoxrayError(f"lighting.focus_distance: {self.focus_distance!r} must be finite and > 0")


_OPTIONS = {"shadows": Shadows, "ao": AmbientOcclusion, "path": PathTracing}
Options = Union[None, Shadows, AmbientOcclusion, PathTracing]


def parse_lighting(lighting: Any) -> Tuple[str, Options]:
    """``(mode, options)`` of a ``lighting=`` value: a mode name, an options object or a dict.

    The options are None for ``"headlight"``, else the mode's options object (defaults where a
    name alone is given).

    Examples
    --------
    >>> parse_lighting("headlight")
    ('headlight', None)
    >>> parse_lighting(PathTracing(spp=8))[0]
    'path'
    >>> parse_lighting("spotlight")
    Traceback (most recent call last):
    ...
    voxray.errors.VoxrayError: lighting: 'spotlight' is not one of 'headlight', 'shadows', 'ao', 'path'
    """
    for mode, cls in _OPTIONS.items():
        if isinstance(lighting, cls):
            return mode, lighting
    if isinstance(lighting, dict):
        options = dict(lighting)
        mode = options.pop("mode", None)
        if mode is None:
            raise VoxrayError(f"lighting: the dict {lighting!r} needs a 'mode' ({', '.join(map(repr, LIGHTING_MODES))})")
    elif isinstance(lighting, str):
        mode, options = lighting, {}
    else:
        raise VoxrayError(f"lighting: {lighting!r} must be a mode name, a dict with 'mode', or an options object "
                          "(voxray.lighting.Shadows, AmbientOcclusion, PathTracing)")
    if mode not in LIGHTING_MODES:
        raise VoxrayError(f"lighting: {mode!r} is not one of {', '.join(map(repr, LIGHTING_MODES))}")
    if mode == "headlight":
        if options:
            raise VoxrayError(f"lighting: 'headlight' takes no options, got {sorted(options)}")
        return mode, None
    cls = _OPTIONS[mode]
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(options) - names
    if unknown:
        raise VoxrayError(f"lighting: unknown options {sorted(unknown)} for {mode!r} (it takes {sorted(names)})")
    return mode, cls(**options)


def parse_lights(lights: Any) -> Tuple[Light, ...]:
    """The rig of a ``lights=`` value: None, a Light or dict, or a list of them.

    Examples
    --------
    >>> [l.kind for l in parse_lights([Light.point((0, 0, 5)), {"kind": "directional", "direction": [0, 1, 0]}])]
    ['point', 'directional']
    """
    if lights is None:
        return ()
    if isinstance(lights, (Light, dict)):
        lights = [lights]
    if isinstance(lights, (str, bytes)) or not hasattr(lights, "__iter__"):
        raise VoxrayError(f"lights: {lights!r} must be a voxray.Light, a dict, or a list of them")
    return tuple(Light.from_dict(item, where=f"lights[{n}]") for n, item in enumerate(lights))


def lighting_options_dict(mode: str, options: Options) -> Dict[str, Any]:
    """The ``{"mode": ..., options...}`` form of ``(mode, options)`` (what a scene file holds).

    Examples
    --------
    >>> lighting_options_dict("ao", AmbientOcclusion(radius=2.0))
    {'mode': 'ao', 'radius': 2.0, 'directions': 12, 'steps': 4, 'strength': 1.0}
    """
    d: Dict[str, Any] = {"mode": mode}
    if options is not None:
        d.update(dataclasses.asdict(options))
    return d
