"""The ``voxray`` command line: ``voxray render``, ``voxray info``, ``voxray view`` and the rest."""

from __future__ import annotations

import math
import re
import signal
import sys
from pathlib import Path
from typing import Any, List, Optional, Tuple

import numpy as np
import typer

from .errors import VoxrayError

# rich_markup_mode=None: click's own help layout, which wraps the help texts and never cuts an
# option's name short on a narrow (80-column) terminal, as rich's tables do.
app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Volume rendering of 3D images (CT, MRI, label fields), headless, on the CPU.")


def _version(value: bool) -> None:
    if value:
        from . import __version__

        typer.echo(f"voxray {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """Volume rendering of 3D images (CT, MRI, label fields), headless, on the CPU."""


def _fail(message: object) -> "typer.Exit":
    if isinstance(message, FileNotFoundError) and message.filename is not None:
        message = f"{message.filename}: no such file or directory"
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=2)


def _floats(text: str, n: int, what: str) -> Tuple[float, ...]:
    parts = [p for p in text.replace(" ", "").split(",") if p != ""]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise _fail(f"{what} {text!r} must be {n} comma-separated numbers") from None
    if len(values) != n:
        raise _fail(f"{what} {text!r} must be {n} comma-separated numbers, got {len(values)}")
    return values


def _size(text: str) -> Tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise _fail(f"--size {text!r} must look like 512x512") from None
    return w, h


def _background(text: str) -> Optional[Tuple[float, ...]]:
    """``none``, ``R,G,B`` in [0, 1], or ``#rrggbb``: one reading for each form (a value above 1
    is an error, not silently taken as 0-255)."""
    t = text.strip()
    if t.lower() in ("none", "transparent"):
        return None
    if t.startswith("#"):
        if not re.fullmatch(r"#[0-9a-fA-F]{6}", t):
            raise _fail(f"--background {text!r}: a hex colour has 6 digits, like #1a2b3c")
        return tuple(int(t[i:i + 2], 16) / 255.0 for i in (1, 3, 5))
    rgb = _floats(text, 3, "--background")
    if any(not (0.0 <= c <= 1.0) for c in rgb):
        raise _fail(f"--background {text!r}: components lie in [0, 1]; for 0-255 values give a hex colour "
                    f"(#{''.join(f'{min(max(int(c), 0), 255):02x}' for c in rgb)}) or divide by 255")
    return rgb


# Options that render and turntable share: one definition each, and one function that turns them
# into render() keywords (_drawing), so the two commands cannot drift apart.
_LABELS = typer.Option(None, "--labels", help="Label colour table: index,name,R,G,B colour file, Slicer .ctbl, ITK-SNAP label description, FreeSurfer LUT.txt, or id;name lines (fallback colours).")
_LABEL_OPACITY = typer.Option(1.0, "--label-opacity", help="Opacity of every label (per unit distance).")
_PRESET = typer.Option(None, "--preset", help="Named transfer function for intensity data (list: voxray presets); --range rescales it onto LO HI.")
_CMAP = typer.Option(None, "--cmap", help="Matplotlib colormap name for continuous data (gray over --range; with no colour option, the automatic transfer function).")
_RANGE = typer.Option(None, "--range", help="Value range LO HI for the colormap and opacity ramp (default the data range with --cmap/--opacity).")
_OPACITY = typer.Option(None, "--opacity", help="Maximum of the opacity ramp (composite), default 1.")
_BLEND = typer.Option(None, "--blend", help="composite|mip|minip|average|additive|iso (default composite, or the preset's)")
_ISO = typer.Option([], "--iso", help="Iso value (repeatable) for --blend iso.")
_INTERP = typer.Option("linear", "--interp", help="nearest|linear|smooth (smooth: label-aware, for --labels)")
_SHADE = typer.Option(None, "--shade/--no-shade", help="Phong shading with a headlight (default off, or the preset's).")
_ZOOM = typer.Option(1.0, "--zoom", help="Zoom factor (>1 magnifies).")
_CLIP_PLANE = typer.Option([], "--clip-plane", help="OX,OY,OZ,NX,NY,NZ in world space; keeps the side the normal points to. Repeatable.")


def _clip_planes(texts: List[str]) -> list:
    planes = []
    for text in texts:
        v = _floats(text, 6, "--clip-plane")
        planes.append((v[:3], v[3:]))
    return planes


def _check_colouring(labels: Optional[Path], preset: Optional[str], opacity: Optional[float]) -> None:
    if labels is not None and preset is not None:
        raise _fail("give --labels (a label field) or --preset (intensity data), not both")
    if preset is not None and opacity is not None:
        raise _fail("--opacity sets the opacity ramp of --cmap; it does not combine with --preset")


def _drawing(vol: "object", *, labels: Optional[Path], label_opacity: float, preset: Optional[str], cmap: Optional[str],
             value_range: Optional[Tuple[float, float]], opacity: Optional[float], blend: Optional[str],
             iso: List[float], interp: str, shade: Optional[bool]) -> dict:
    """The render() keywords of the colouring options; none of --labels, --preset, --cmap, --range
    and --opacity leaves the colouring to voxray.render's automatic transfer function."""
    import voxray

    kwargs: dict = {}
    if labels is not None:
        kwargs["labels"] = _label_table(labels, label_opacity)
    elif preset is not None:
        named = voxray.preset(preset)
        scale_to = value_range if value_range is not None else (vol.range if named.units == "normalized" else None)  # type: ignore[attr-defined]
        given = named.render_kwargs(range=scale_to)
        preset_blend, preset_shade = given.pop("blend"), given.pop("shade")
        kwargs.update(given)
        blend = preset_blend if blend is None else blend
        shade = preset_shade if shade is None else shade
    elif cmap is not None or value_range is not None or opacity is not None:
        lo, hi = value_range if value_range is not None else vol.range  # type: ignore[attr-defined]
        kwargs["cmap"] = cmap or "gray"
        kwargs["range"] = (lo, hi)
        if opacity is not None:
            kwargs["opacity"] = voxray.OpacityTF.ramp(lo, hi, hi_opacity=opacity)
    kwargs.update(blend=blend or "composite", iso=iso or None, interpolation=interp, shade=bool(shade))
    return kwargs


@app.command()
def render(
    input: Optional[Path] = typer.Argument(None, help="Volume file (.mha/.mhd/.nrrd/.nii/.nii.gz/.vtk) or DICOM folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Output PNG."),
    scene: Optional[Path] = typer.Option(None, "--scene", help="Render a scene file (JSON/TOML: several volumes, see docs/scene-file.md) instead of INPUT; --size and the camera options apply on top of its view."),
    size: Optional[str] = typer.Option(None, "--size", help="Image size WxH (default 512x512, or the scene's)."),
    azimuth: float = typer.Option(0.0, "--azimuth", help="Degrees about the view up (after VTK's reset camera)."),
    elevation: float = typer.Option(0.0, "--elevation", help="Degrees about the camera's right axis."),
    roll: float = typer.Option(0.0, "--roll", help="Degrees about the view direction."),
    zoom: float = _ZOOM,
    parallel: bool = typer.Option(False, "--parallel", help="Parallel (orthographic) projection."),
    labels: Optional[Path] = _LABELS,
    label_opacity: float = _LABEL_OPACITY,
    preset: Optional[str] = _PRESET,
    cmap: Optional[str] = _CMAP,
    value_range: Optional[Tuple[float, float]] = _RANGE,
    opacity: Optional[float] = _OPACITY,
    blend: Optional[str] = _BLEND,
    iso: List[float] = _ISO,
    interp: str = _INTERP,
    classify_first: Optional[bool] = typer.Option(None, "--classify-first/--interpolate-first",
                                                  help="Classify voxels before interpolating (default for --labels)."),
    shade: Optional[bool] = _SHADE,
    clip_plane: List[str] = _CLIP_PLANE,
    sample_distance: Optional[float] = typer.Option(None, "--sample-distance", help="World distance between samples (default: smallest spacing)."),
    opacity_unit_distance: float = typer.Option(1.0, "--opacity-unit-distance", help="World distance over which opacity applies as given."),
    background: str = typer.Option("0,0,0", "--background", help="R,G,B in [0,1], #rrggbb, or 'none' for transparent."),
    threads: Optional[int] = typer.Option(None, "--threads", help="Worker threads (default: all cores)."),
    backend: str = typer.Option("auto", "--backend", help="auto (a hardware GPU, else the CPU) | cpu | gpu | gpu-software"),
    level: Optional[int] = typer.Option(None, "--level", help="Zarr/OME-Zarr input: draw this level (0 = finest) instead of the one whose voxels are about a pixel."),
    memory_limit: str = typer.Option("2GiB", "--memory-limit", help="Zarr/OME-Zarr input: bytes for the bricks in view and their cache."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Zarr/OME-Zarr input: render across N worker processes of a local Dask cluster (sort-last, docs/distributed.md)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Zarr/OME-Zarr input: render across the workers of a running Dask scheduler (tcp://host:8786)."),
    lighting: str = typer.Option("headlight", "--lighting", help="headlight | shadows | ao | path (docs/lighting.md, docs/pathtrace.md)."),
    spp: int = typer.Option(64, "--spp", help="--lighting path: samples per pixel."),
    light: List[str] = typer.Option([], "--light", help="A light for --lighting shadows, repeatable: directional:X,Y,Z (direction of travel) or point:X,Y,Z (world position)."),
) -> None:
    """Render INPUT (or a --scene file of several volumes) to a PNG."""
    if scene is not None:
        if input is not None:
            raise _fail("give a volume file or --scene FILE, not both")
        _render_scene(scene, output, size=size, azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom,
                      threads=threads, backend=backend)
        return
    if input is None:
        raise _fail("give a volume file to render (or --scene FILE)")
    _check_colouring(labels, preset, opacity)
    import voxray

    w, h = _size(size or "512x512")
    planes = _clip_planes(clip_plane)
    bg = _background(background)
    from .multiscale import is_zarr

    if level is not None and not is_zarr(input):
        raise _fail("--level picks a level of a Zarr/OME-Zarr store; this input has one")
    if workers is not None or scheduler is not None:
        if workers is not None and scheduler is not None:
            raise _fail("give --workers N (a local cluster) or --scheduler ADDRESS (a running one), not both")
        if not is_zarr(input):
            raise _fail("--workers/--scheduler render a Zarr/OME-Zarr store across a cluster; this input is not one")
        if workers is not None and workers < 1:
            raise _fail(f"--workers {workers}: give at least 1")
    try:
        # A Zarr store is opened lazily: the frame reads its level's bricks in view.
        vol = voxray.open(input, level=level, memory_limit=memory_limit) if is_zarr(input) else voxray.read(input)
        kwargs = _drawing(vol, labels=labels, label_opacity=label_opacity, preset=preset, cmap=cmap,
                          value_range=value_range, opacity=opacity, blend=blend, iso=iso, interp=interp, shade=shade)
        common = dict(size=(w, h), azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, parallel=parallel,
                      classify_first=classify_first, clip_planes=planes, sample_distance=sample_distance,
                      opacity_unit_distance=opacity_unit_distance, background=bg, threads=threads, backend=backend,
                      lighting=_lighting(lighting, spp), lights=[_light(text) for text in light], **kwargs)
        if workers is not None or scheduler is not None:
            from .distributed import connect

            client, to_close = connect(workers, scheduler)
            try:
                img = voxray.render(vol, cluster=client, **common)
            finally:
                for thing in to_close:
                    thing.close()
        else:
            img = voxray.render(vol, **common)
        with _NewFolders(output):
            img.save(output)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    typer.echo(f"wrote {output} ({w}x{h})")
    frame = getattr(vol, "last_frame", None)
    if frame is not None:
        typer.echo(f"level {frame['level']} of {len(vol.levels)}: {frame['bricks']} bricks in view, "
                   f"{frame['bricks_read']} read, {frame['bricks_skipped']} left unread (transparent)")


def _lighting(name: str, spp: int) -> Any:
    """``--lighting`` with ``--spp`` for the path tracer."""
    if name != "path":
        return name
    from .lighting import PathTracing

    if spp < 1:
        raise _fail(f"--spp {spp}: give at least 1 sample per pixel")
    return PathTracing(spp=spp)


def _light(text: str) -> Any:
    """The light of a ``--light KIND:X,Y,Z`` option."""
    from .lighting import Light

    kind, _, xyz = text.partition(":")
    makers = {"directional": Light.directional, "point": Light.point}
    try:
        values = tuple(float(v) for v in xyz.split(","))
    except ValueError:
        values = ()
    if kind not in makers or len(values) != 3:
        raise _fail(f"--light {text!r}: give directional:X,Y,Z or point:X,Y,Z")
    return makers[kind](values)


def _render_scene(path: Path, output: Path, *, size: Optional[str], azimuth: float, elevation: float, roll: float,
                  zoom: float, threads: Optional[int], backend: str = "auto") -> None:
    import voxray

    try:
        scene = voxray.Scene.load(path)
        # render() orbits on top of the scene's own view and keeps its size and backend unless given.
        img = voxray.render(scene, size=_size(size) if size is not None else None, azimuth=azimuth, elevation=elevation,
                            roll=roll, zoom=zoom, threads=threads, backend=backend)
        with _NewFolders(output):
            img.save(output)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    h, w = img.premultiplied.shape[:2]
    typer.echo(f"wrote {output} ({w}x{h}, {len(scene.layers)} volumes)")


@app.command()
def info(
    input: Optional[Path] = typer.Argument(None, help="Volume file or DICOM folder."),
    labels: Optional[Path] = typer.Option(None, "--labels", help="Label colour table: count the voxels of each label and name them."),
    counts: bool = typer.Option(False, "--counts", help="Count the voxels of each distinct integer value (a label field)."),
    max_labels: int = typer.Option(256, "--max-labels", help="List the counts when there are at most this many distinct values."),
    gpu: bool = typer.Option(False, "--gpu", help="List the GPU adapters and which one --backend auto uses."),
) -> None:
    """Print dims, spacing, origin, direction, type and value range of INPUT; the voxels per label with
    --labels or --counts (--gpu: the GPUs)."""
    import voxray

    from .render import gpu_adapters

    if gpu:
        adapters, auto = gpu_adapters()
        if not adapters:
            typer.echo("gpu adapters: none (every backend renders on the CPU; --backend gpu fails)")
        for n, a in enumerate(adapters):
            kind = "software" if a["software"] else "hardware"
            typer.echo(f"gpu {n}: {a['name']} ({a['backend']}, {a['device_type']}, {kind}; driver {a['driver']}; "
                       f"3D textures up to {a['max_texture_dimension_3d']}^3)")
        chosen = "the CPU engine (no hardware GPU)" if auto is None else f"gpu {auto}: {adapters[auto]['name']}"
        typer.echo(f"--backend auto uses: {chosen}")
        if input is None:
            return
    if input is None:
        raise _fail("give a volume file (or --gpu)")
    from .multiscale import is_zarr

    if is_zarr(input):
        _pyramid_info(str(input))
        return
    try:
        vol = voxray.read(input)
        names = {}
        if labels is not None:
            names = _label_table(labels, 1.0).names
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    fmt = lambda v: "(" + ", ".join(f"{x:g}" for x in v) + ")"  # noqa: E731
    nx, ny, nz = vol.dims
    typer.echo(f"file:      {input}")
    typer.echo(f"dims:      {nx} x {ny} x {nz}  ({nx * ny * nz} voxels)")
    typer.echo(f"type:      {vol.dtype}")
    if vol.is_rescaled:
        typer.echo(f"stored:    {vol.stored_dtype}, value = stored * {vol.rescale[0]:.9g} + {vol.rescale[1]:.9g}")
    typer.echo(f"spacing:   {fmt(vol.spacing)}")
    typer.echo(f"origin:    {fmt(vol.origin)}")
    typer.echo("direction: " + "  ".join(fmt(row) for row in vol.direction))
    b = vol.bounds
    typer.echo(f"bounds:    x [{b[0]:g}, {b[1]:g}]  y [{b[2]:g}, {b[3]:g}]  z [{b[4]:g}, {b[5]:g}]")
    typer.echo(f"range:     [{vol.range[0]:g}, {vol.range[1]:g}]")
    if not (counts or labels is not None):
        return  # an image is not taken for a label field unless asked: a uint8 MRI has <= 256 values too
    try:
        values, voxels = value_counts(vol)
    except VoxrayError as exc:
        raise _fail(exc) from None
    if len(values) <= max_labels:
        typer.echo(f"labels:    {len(values)} distinct values")
        for v, c in zip(values.tolist(), voxels.tolist()):
            name = names.get(int(v), "")
            typer.echo(f"  {int(v):>6}  {c:>10}  {name}".rstrip())
    else:
        typer.echo(f"labels:    {len(values)} distinct integer values (more than --max-labels {max_labels}; not listed)")


#: Integer volumes whose values span at most this many ids are counted with one np.bincount pass.
_BINCOUNT_SPAN = 1 << 24
#: Voxels per pass of the streaming count: bounds its temporaries (int64 copies) whatever the volume's size.
_COUNT_CHUNK = 1 << 22


def value_counts(vol: "object") -> Tuple[np.ndarray, np.ndarray]:
    """(distinct values, voxels of each) of a label volume, streaming over the stored voxels (so a
    memory-mapped volume is read once, never copied whole); an error for non-integer values."""
    a = vol.stored_array  # type: ignore[attr-defined]
    slope, intercept = vol.rescale  # type: ignore[attr-defined]
    flat = a.reshape(-1)
    lo, hi = float(flat.min()), float(flat.max())
    if hi - lo < _BINCOUNT_SPAN and lo == int(lo) and hi == int(hi):
        lo_i = int(lo)
        total = np.zeros(int(hi) - lo_i + 1, dtype=np.int64)
        for start in range(0, flat.size, _COUNT_CHUNK):
            part = flat[start:start + _COUNT_CHUNK]
            if part.dtype.kind == "f" and not np.all(np.mod(part, 1) == 0):
                bad = part[np.mod(part, 1) != 0][0]
                raise VoxrayError(f"{input_name(vol)} holds non-integer values (e.g. {bad:g}): not a label field; "
                                  "--counts and --labels count integer labels")
            total += np.bincount(part.astype(np.int64) - lo_i, minlength=total.size)
        present = np.flatnonzero(total)
        stored, voxels = present + lo_i, total[present]
    else:
        stored, voxels = np.unique(flat, return_counts=True)
    values = stored.astype(np.float64) * slope + intercept if (slope, intercept) != (1.0, 0.0) else stored
    if np.asarray(values).dtype.kind == "f":
        if not np.all(np.mod(values, 1) == 0):
            bad = values[np.mod(values, 1) != 0][0]
            raise VoxrayError(f"{input_name(vol)} holds non-integer values (e.g. {bad:g}): not a label field; "
                              "--counts and --labels count integer labels")
        values = values.astype(np.int64)
    return np.asarray(values), voxels


def input_name(vol: "object") -> str:
    return str(getattr(vol, "name", None) or "the volume")


def _pyramid_info(source: str) -> None:
    """The levels of a Zarr store (shapes, chunks, bytes, placement), its channels and labels,
    from the metadata alone: no voxel is read."""
    import voxray

    try:
        ms = voxray.open(source)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    fmt = lambda v: "(" + ", ".join(f"{x:g}" for x in v) + ")"  # noqa: E731
    typer.echo(f"store:     {source}")
    typer.echo(f"name:      {ms.name}")
    typer.echo("axes:      " + ", ".join(f"{n} ({t}{', ' + u if u else ''})" for n, t, u in ms.axes))
    typer.echo(f"type:      {ms.levels[0].dtype}")
    if len(ms.channels) > 1:
        typer.echo(f"channels:  {len(ms.channels)}: {', '.join(ms.channels)}")
    if ms.time_points > 1:
        typer.echo(f"time:      {ms.time_points} points")
    typer.echo(f"levels:    {len(ms.levels)}")
    for lv in ms.levels:
        dims = " x ".join(map(str, lv.shape[::-1]))
        chunks = " x ".join(map(str, lv.chunks[::-1]))
        bricks = math.prod(-(-n // c) for n, c in zip(lv.shape, lv.chunks))
        ranged = ", ranges" if ms.has_brick_ranges(lv.index) else ""
        typer.echo(f"  {lv.index}: {dims:<22} chunks {chunks:<16} ({bricks} bricks{ranged}) {lv.nbytes / 2**20:>10.2f} "
                   f"MiB per channel  spacing {fmt(lv.spacing)}  origin {fmt(lv.origin)}")
    for name, labels in ms.labels.items():
        typer.echo(f"labels:    {name}: {len(labels.levels)} levels, finest "
                   f"{' x '.join(map(str, labels.levels[0].shape[::-1]))} {labels.levels[0].dtype}")


@app.command()
def convert(
    input: Path = typer.Argument(..., help="Any volume voxray reads (file, DICOM folder, Zarr store)."),
    output: Path = typer.Option(..., "-o", "--output", help="The OME-Zarr store to write (OUT.ome.zarr)."),
    chunks: int = typer.Option(128, "--chunks", help="Chunk side in voxels (cubes)."),
    levels: Optional[int] = typer.Option(None, "--levels", help="Number of levels (default: until one chunk holds the coarsest)."),
    labels: bool = typer.Option(False, "--labels", help="A label volume: coarser levels by the most frequent id, not the mean."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing store (once the new one is complete)."),
) -> None:
    """Write INPUT as an OME-Zarr pyramid (NGFF 0.4), level by level, atomically."""
    from .convert import convert as convert_volume

    try:
        with typer.progressbar(length=1, label="converting", file=sys.stderr) as bar:
            last = [0]

            def step(done: int, total: int) -> None:
                bar.length = total
                bar.update(done - last[0])
                last[0] = done

            convert_volume(str(input), output, chunks=chunks, levels=levels, labels=labels, overwrite=overwrite,
                           progress=step)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    typer.echo(f"wrote {output}")


# --- voxray export points|mesh, voxray turntable (python/voxray/export.py, turntable.py) -------

export_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None,
                         help="Point clouds and surface meshes from a volume, in world coordinates.")
app.add_typer(export_app, name="export")


def _label_list(values: List[str]) -> List[object]:
    """``--label 3 --label 5,liver`` -> [3, 5, 'liver'] (ids as ints, anything else a name)."""
    out: List[object] = []
    for text in values:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            try:
                out.append(int(part))
            except ValueError:
                out.append(part)
    return out


def _subsample_arg(text: Optional[str]) -> Optional[object]:
    if text is None:
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        raise _fail(f"--subsample {text!r} must be a fraction in (0, 1] (e.g. 0.1) or a step N (every N-th voxel)") from None


class _NewFolders:
    """Creates the output's missing parent folders, and removes them again if the command fails."""

    def __init__(self, path: Path):
        self.created: List[Path] = []
        parent = path.absolute().parent
        while not parent.exists():
            self.created.append(parent)
            parent = parent.parent

    def __enter__(self) -> "_NewFolders":
        for folder in reversed(self.created):
            folder.mkdir()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            for folder in self.created:
                try:
                    folder.rmdir()
                except OSError:
                    break


_EXPORT_LABELS = typer.Option(None, "--labels", help="Label colour table (as for render) for names and colours.")
_COLORS = typer.Option(None, "--colors", hidden=True, help="Deprecated spelling of --labels (the colour table).")


def _export_labels(labels: Optional[str], colors: Optional[Path], label: List[str]) -> Optional[Path]:
    """The colour table of an export command (appending old-style ids to ``label``). --labels was
    once the ids (now --label) and --colors the table (now --labels): both old spellings still
    work, with a message on stderr."""
    table: Optional[Path] = None
    if labels is not None:
        if not Path(labels).exists() and re.fullmatch(r"[\w ,+-]+", labels):
            typer.echo(f"voxray: --labels {labels} as label ids is deprecated; use --label {labels} "
                       "(--labels is the colour table, as in render and info)", err=True)
            label.append(labels)
        else:
            table = Path(labels)
    if colors is not None:
        if table is not None:
            raise _fail("give the colour table once: --labels FILE (--colors is its old name)")
        typer.echo("voxray: --colors is deprecated; the colour table is --labels FILE, as in render and info", err=True)
        table = colors
    return table


@export_app.command("points")
def export_points_cmd(
    input: Path = typer.Argument(..., help="Volume file (.mha/.mhd/.nrrd/.nii/.nii.gz/.vtk) or DICOM folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .xyz, .csv, .pts, .ply, .las or .pcd."),
    value_range: Optional[Tuple[float, float]] = typer.Option(None, "--range", help="Select voxels with LO <= value <= HI."),
    label: List[str] = typer.Option([], "--label", help="Select these label ids or names (repeatable, or comma-separated)."),
    labels: Optional[str] = _EXPORT_LABELS,
    colors: Optional[Path] = _COLORS,
    cmap: Optional[str] = typer.Option(None, "--cmap", help="Colour value exports with this matplotlib colormap over --range."),
    subsample: Optional[str] = typer.Option(None, "--subsample", help="A fraction in (0, 1] (random, --seed) or an integer N (every N-th voxel)."),
    jitter: str = typer.Option("center", "--jitter", help="center: points on the voxel centres; random: anywhere in the voxel."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random subsampling and jitter."),
) -> None:
    """Write the voxels selected by --range or --label as a point cloud in world coordinates.

    With neither, every non-zero voxel is written. The attribute is the voxel value (or the label
    with --label/--labels) and the colour the label's (docs/export.md lists the columns per format).
    """
    import voxray

    colors = _export_labels(labels, colors, label)
    if value_range is not None and label:
        raise _fail("give either --range or --label, not both")
    step = _subsample_arg(subsample)
    try:
        vol = voxray.read(input)
        table = _label_table(colors, 1.0) if colors is not None else None
        with _NewFolders(output):
            n = voxray.export_points(vol, output, range=value_range, labels=_label_list(label) or None,
                                     label_table=table, cmap=cmap, subsample=step, jitter=jitter, seed=seed)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    typer.echo(f"wrote {output} ({n} points)")


@export_app.command("mesh")
def export_mesh_cmd(
    input: Path = typer.Argument(..., help="Volume file or DICOM folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .stl, .ply or .obj; {label} or {name} in it writes one file per label."),
    iso: List[float] = typer.Option([], "--iso", help="Iso value: the surface around the voxels above it (repeatable)."),
    label: List[str] = typer.Option([], "--label", help="Label ids or names, or 'all' (repeatable, or comma-separated)."),
    labels: Optional[str] = _EXPORT_LABELS,
    colors: Optional[Path] = _COLORS,
    smooth: int = typer.Option(0, "--smooth", help="Taubin smoothing iterations (10-30 suit label fields)."),
    decimate: Optional[float] = typer.Option(None, "--decimate", help="Fraction of the faces to remove, in [0, 1)."),
) -> None:
    """Extract iso-value (--iso) or per-label (--label) surfaces with marching cubes, in world coordinates."""
    import voxray

    colors = _export_labels(labels, colors, label)
    if bool(iso) == bool(label):
        raise _fail("give --iso VALUE or --label ID (or --label all), one of the two")
    labels_arg: Optional[object] = None
    if label:
        items = _label_list(label)
        labels_arg = "all" if items == ["all"] else items
    try:
        vol = voxray.read(input)
        table = _label_table(colors, 1.0) if colors is not None else None
        with _NewFolders(output):
            report = voxray.export_mesh(vol, output, iso=iso or None, labels=labels_arg, label_table=table,
                                        smooth=smooth, decimate=decimate)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    for part in report.parts:
        what = f"label {part.label}" + (f" ({part.name})" if part.name else "") if part.label is not None else f"iso {part.iso:g}"
        closed = "watertight" if part.watertight else "NOT watertight"
        typer.echo(f"  {what}: {part.vertices} vertices, {part.faces} faces, {closed}, volume {part.volume:.6g}")
    if report.missing:
        typer.echo(f"  not in the volume (no surface): label {', '.join(map(str, report.missing))}")
    typer.echo(f"wrote {', '.join(map(str, report.paths))} ({report.vertices} vertices, {report.faces} faces)")


@app.command()
def turntable(
    input: Optional[Path] = typer.Argument(None, help="Volume file or DICOM folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .gif or .mp4."),
    scene: Optional[Path] = typer.Option(None, "--scene", help="Spin a scene file (several volumes) instead of INPUT; its view is the start."),
    frames: int = typer.Option(36, "--frames", help="Number of frames over one turn."),
    size: str = typer.Option("256x256", "--size", help="Frame size WxH (even numbers for MP4)."),
    elevation: Optional[float] = typer.Option(None, "--elevation", help="Camera tilt, degrees (default 20, or the scene's)."),
    fps: float = typer.Option(12.0, "--fps", help="Frames per second."),
    zoom: float = _ZOOM,
    labels: Optional[Path] = _LABELS,
    label_opacity: float = _LABEL_OPACITY,
    preset: Optional[str] = _PRESET,
    cmap: Optional[str] = _CMAP,
    value_range: Optional[Tuple[float, float]] = _RANGE,
    opacity: Optional[float] = _OPACITY,
    blend: Optional[str] = _BLEND,
    iso: List[float] = _ISO,
    interp: str = _INTERP,
    shade: Optional[bool] = _SHADE,
    clip_plane: List[str] = _CLIP_PLANE,
    background: str = typer.Option("0,0,0", "--background", help="R,G,B in [0,1] or #rrggbb."),
    progress: Optional[bool] = typer.Option(None, "--progress/--no-progress", help="Progress bar (default: on a terminal)."),
) -> None:
    """Render INPUT spinning once around its vertical axis to an animated GIF or MP4."""
    import voxray

    w, h = _size(size)
    bg = _background(background)
    if (scene is None) == (input is None):
        raise _fail("give a volume file or --scene FILE (one of them)")
    if scene is not None:
        try:
            loaded = voxray.Scene.load(scene)
            with _NewFolders(output):
                # Rendering a Scene orbits on top of its own view: start there, tilted to --elevation.
                tilt = 0.0 if elevation is None else elevation - loaded.view["elevation"]
                voxray.turntable(loaded, output, frames=frames, size=(w, h), fps=fps, progress=progress,
                                 azimuth=0.0, elevation=tilt)
        except (VoxrayError, FileNotFoundError) as exc:
            raise _fail(exc) from None
        typer.echo(f"wrote {output} ({frames} frames, {w}x{h}, {len(loaded.layers)} volumes)")
        return
    _check_colouring(labels, preset, opacity)
    elevation = 20.0 if elevation is None else elevation
    planes = _clip_planes(clip_plane)
    try:
        vol = voxray.read(input)
        kwargs = _drawing(vol, labels=labels, label_opacity=label_opacity, preset=preset, cmap=cmap,
                          value_range=value_range, opacity=opacity, blend=blend, iso=iso, interp=interp, shade=shade)
        with _NewFolders(output):
            voxray.turntable(vol, output, frames=frames, size=(w, h), elevation=elevation, fps=fps, progress=progress,
                             zoom=zoom, clip_planes=planes, background=bg, **kwargs)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    typer.echo(f"wrote {output} ({frames} frames, {w}x{h})")


@app.command("batch")
def batch_cmd(
    manifest: Path = typer.Argument(..., help="CSV/TSV (a header of column names) or JSON manifest: one row per input (docs/distributed.md)."),
    output: Path = typer.Option(..., "-o", "--output", help="Output folder (created): the rows' images, index.html, index.csv."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Worker processes of a local Dask cluster (default one per core; 0: in this process, without Dask)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Address of a running Dask scheduler (tcp://host:8786) instead of a local cluster."),
    backend: str = typer.Option("cpu", "--backend", help="Engine of every row: cpu (default: the same bytes on every worker) | auto | gpu | gpu-software."),
    progress: Optional[bool] = typer.Option(None, "--progress/--no-progress", help="Dask's progress bar (default: on a terminal)."),
) -> None:
    """Render every row of MANIFEST on dask.distributed; a rerun skips the rows already complete.
    Exits 1 when a row failed (the summary names each with its reason)."""
    from .batch import batch

    if workers is not None and scheduler is not None:
        raise _fail("give --workers N (a local cluster) or --scheduler ADDRESS (a running one), not both")
    try:
        result = batch(manifest, output, workers=workers, scheduler=scheduler, backend=backend, progress=progress)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    typer.echo(str(result))
    typer.echo(f"wrote {result.index}")
    if result.failed:
        raise typer.Exit(code=1)


def _label_table(path: Path, opacity: float) -> "object":
    """A LabelTable from any colour-table format (detected), ``opacity`` times the file's alpha."""
    import voxray

    return voxray.LabelTable.from_file(path, opacity=opacity)


@app.command()
def view(
    files: Optional[List[Path]] = typer.Argument(None, help="Volume files (or DICOM folders) to show together."),
    scene: Optional[Path] = typer.Option(None, "--scene", help="Open a scene file (JSON/TOML) instead of FILEs."),
    labels: List[str] = typer.Option([], "--labels", help="Label colour table of the n-th FILE (repeat in FILE order; 'none' skips a file)."),
    label_opacity: float = typer.Option(1.0, "--label-opacity", help="Opacity of every label (per unit distance)."),
    size: Optional[str] = typer.Option(None, "--size", help="Render size WxH (default 512x512, or the scene's)."),
    port: int = typer.Option(0, "--port", help="Port (default: a free one)."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on; any other than loopback requires the random access token printed in the URL."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Print the URL only; do not open a browser."),
    render_budget: float = typer.Option(4e9, "--render-budget", help="Samples per frame at most (pixels x samples along the longest ray); dearer frames are refused with a message saying what to lower."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Render on a local Dask cluster of N worker processes (OME-Zarr/Zarr stores; docs/distributed.md)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Render on the Dask cluster of this scheduler (tcp://host:8786); its workers read the stores themselves."),
) -> None:
    """Open the interactive viewer in the browser (docs/viewer.md): orbit, edit transfer functions and
    labels, move volumes, save PNGs and scene files."""
    from .viewer import ViewerError, ViewerSession, serve
    from .viewer.server import Limits

    if (scene is None) == (not files):
        raise _fail("give volume files or --scene FILE (one of them)")
    if not (render_budget > 0 and render_budget != float("inf")):
        raise _fail(f"--render-budget {render_budget:g}: give a positive number of samples")
    wh = _size(size) if size is not None else None
    try:
        if scene is not None:
            if labels:
                raise _fail("--labels goes with FILEs; a scene file names its own label tables")
            session = ViewerSession.from_scene_file(scene, size=wh)
        else:
            tables = [None if t.strip().lower() in ("", "none", "-") else Path(t) for t in labels]
            session = ViewerSession.from_files(list(files or []), labels=tables, label_opacity=label_opacity,
                                               size=wh or (512, 512))
    except (ViewerError, VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    closers: list = []
    if workers is not None or scheduler is not None:
        from .distributed import connect

        if workers is not None and scheduler is not None:
            raise _fail("give --workers N (a local cluster) or --scheduler ADDRESS, not both")
        if workers is not None and workers < 1:
            raise _fail(f"--workers {workers}: give at least 1")
        try:
            _check_cluster_scene(session)
            session.cluster, closers = connect(workers, scheduler, what="voxray view --workers/--scheduler")
        except (ViewerError, VoxrayError) as exc:
            raise _fail(exc) from None
    try:
        serve(session, host=host, port=port, open_browser=not no_browser, limits=Limits(render_budget=render_budget))
    except ViewerError as exc:  # a bad --port or --render-budget
        raise _fail(exc) from None
    except OSError as exc:  # the port is taken, the address is not this machine's, ...
        raise _fail(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    finally:
        for closer in closers:
            closer.close()


def _check_cluster_scene(session: Any) -> None:
    """Refuses, before a cluster starts, a viewer scene that a cluster cannot draw."""
    from .viewer import ViewerError

    scene = session.build(session.initial)
    for n, layer in enumerate(scene.layers):
        if layer._frame_source is None:
            raise ViewerError(f"volume {n} ({layer.name}) is not a Zarr/OME-Zarr store: a cluster renders stores, whose "
                              "bricks its workers read themselves (voxray convert FILE -o OUT.ome.zarr)")


@app.command("presets")
def presets_cmd() -> None:
    """List the named transfer functions of --preset, with their description and source."""
    from .presets import PRESETS

    for p in PRESETS.values():
        lo, hi = p.value_range
        typer.echo(p.name)
        typer.echo(f"    {p.description}")
        typer.echo(f"    blend {p.blend}, shading {'on' if p.shade else 'off'}, points over [{lo:g}, {hi:g}] ({p.units})")
        typer.echo(f"    source: {p.source}")


def _terminate(signum: int, _frame: object) -> None:
    # SIGTERM as an exception in the main thread: every open atomic write (voxray._atomic) removes
    # its temporary on the way out, so a killed render or turntable leaves no hidden .tmp file.
    raise SystemExit(128 + signum)


def _interrupt(signum: int, _frame: object) -> None:
    # Ctrl-C: say so, then KeyboardInterrupt as Python would. A render stops at its next tile (the
    # native call runs the signal handlers while it waits), open atomic writes remove their
    # temporaries on the way out, the target is untouched, and typer exits with status 130.
    typer.echo("voxray: interrupted", err=True)
    raise KeyboardInterrupt


def main() -> None:
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _interrupt)
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    main()
