"""The ``voxray`` command line: ``voxray render`` and ``voxray info``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
import typer

from .errors import VoxrayError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Volume rendering of 3D images (CT, MRI, label fields), headless, on the CPU.")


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
    if text.lower() in ("none", "transparent"):
        return None
    rgb = _floats(text, 3, "--background")
    if any(c > 1.0 for c in rgb):  # 0-255 given
        rgb = tuple(c / 255.0 for c in rgb)
    return rgb


@app.command()
def render(
    input: Path = typer.Argument(..., help="Volume file (.mha/.mhd/.nrrd/.nii/.nii.gz/.vtk) or DICOM folder."),
    output: Path = typer.Option(..., "-o", "--output", help="Output PNG."),
    size: str = typer.Option("512x512", "--size", help="Image size WxH."),
    azimuth: float = typer.Option(0.0, "--azimuth", help="Degrees about the view up (after VTK's reset camera)."),
    elevation: float = typer.Option(0.0, "--elevation", help="Degrees about the camera's right axis."),
    roll: float = typer.Option(0.0, "--roll", help="Degrees about the view direction."),
    zoom: float = typer.Option(1.0, "--zoom", help="Zoom factor (>1 magnifies)."),
    parallel: bool = typer.Option(False, "--parallel", help="Parallel (orthographic) projection."),
    labels: Optional[Path] = typer.Option(None, "--labels", help="Label colour file: index,name,R,G,B lines."),
    label_opacity: float = typer.Option(1.0, "--label-opacity", help="Opacity of every label (per unit distance)."),
    cmap: str = typer.Option("gray", "--cmap", help="Matplotlib colormap name for continuous data."),
    value_range: Optional[Tuple[float, float]] = typer.Option(None, "--range", help="Value range LO HI for the colormap and opacity ramp."),
    opacity: Optional[float] = typer.Option(None, "--opacity", help="Maximum of the opacity ramp (composite), default 1."),
    blend: str = typer.Option("composite", "--blend", help="composite|mip|minip|average|additive|iso"),
    iso: List[float] = typer.Option([], "--iso", help="Iso value (repeatable) for --blend iso."),
    interp: str = typer.Option("linear", "--interp", help="nearest|linear"),
    classify_first: Optional[bool] = typer.Option(None, "--classify-first/--interpolate-first",
                                                  help="Classify voxels before interpolating (default for --labels)."),
    shade: bool = typer.Option(False, "--shade/--no-shade", help="Phong shading with a headlight."),
    clip_plane: List[str] = typer.Option([], "--clip-plane", help="OX,OY,OZ,NX,NY,NZ in world space; keeps the side the normal points to. Repeatable."),
    sample_distance: Optional[float] = typer.Option(None, "--sample-distance", help="World distance between samples (default: smallest spacing)."),
    opacity_unit_distance: float = typer.Option(1.0, "--opacity-unit-distance", help="World distance over which opacity applies as given."),
    background: str = typer.Option("0,0,0", "--background", help="R,G,B in [0,1] (or 0-255), or 'none' for transparent."),
    threads: Optional[int] = typer.Option(None, "--threads", help="Worker threads (default: all cores)."),
) -> None:
    """Render INPUT to a PNG."""
    import voxray

    w, h = _size(size)
    planes = []
    for text in clip_plane:
        v = _floats(text, 6, "--clip-plane")
        planes.append((v[:3], v[3:]))
    bg = _background(background)
    try:
        vol = voxray.read(input)
        kwargs: dict = {}
        if labels is not None:
            kwargs["labels"] = voxray.LabelTable.from_colorfile(labels, opacity=label_opacity)
        else:
            lo, hi = value_range if value_range is not None else vol.range
            kwargs["cmap"] = cmap
            kwargs["range"] = (lo, hi)
            if opacity is not None:
                kwargs["opacity"] = voxray.OpacityTF.ramp(lo, hi, hi_opacity=opacity)
        img = voxray.render(
            vol, size=(w, h), azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, parallel=parallel,
            blend=blend, iso=iso or None, interpolation=interp, classify_first=classify_first, shade=shade,
            clip_planes=planes, sample_distance=sample_distance, opacity_unit_distance=opacity_unit_distance,
            background=bg, threads=threads, **kwargs,
        )
        output.parent.mkdir(parents=True, exist_ok=True)
        img.save(output)
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    typer.echo(f"wrote {output} ({w}x{h})")


@app.command()
def info(
    input: Path = typer.Argument(..., help="Volume file or DICOM folder."),
    labels: Optional[Path] = typer.Option(None, "--labels", help="Colour file to name the labels."),
    max_labels: int = typer.Option(256, "--max-labels", help="List per-value counts when there are at most this many distinct integer values."),
) -> None:
    """Print dims, spacing, origin, direction, type, value range and label counts of INPUT."""
    import voxray

    try:
        vol = voxray.read(input)
        names = {}
        if labels is not None:
            names = voxray.LabelTable.from_colorfile(labels).names
    except (VoxrayError, FileNotFoundError) as exc:
        raise _fail(exc) from None
    a = vol.array
    fmt = lambda v: "(" + ", ".join(f"{x:g}" for x in v) + ")"  # noqa: E731
    typer.echo(f"file:      {input}")
    typer.echo(f"dims:      {vol.dims[0]} x {vol.dims[1]} x {vol.dims[2]}  ({a.size} voxels)")
    typer.echo(f"type:      {vol.dtype}")
    typer.echo(f"spacing:   {fmt(vol.spacing)}")
    typer.echo(f"origin:    {fmt(vol.origin)}")
    typer.echo("direction: " + "  ".join(fmt(row) for row in vol.direction))
    b = vol.bounds
    typer.echo(f"bounds:    x [{b[0]:g}, {b[1]:g}]  y [{b[2]:g}, {b[3]:g}]  z [{b[4]:g}, {b[5]:g}]")
    typer.echo(f"range:     [{vol.range[0]:g}, {vol.range[1]:g}]")
    integral = a.dtype.kind in "iu" or bool(np.all(np.mod(a, 1) == 0))
    if integral:
        values, counts = np.unique(a, return_counts=True)
        if len(values) <= max_labels:
            typer.echo(f"labels:    {len(values)} distinct values")
            for v, c in zip(values, counts):
                name = names.get(int(v), "")
                typer.echo(f"  {int(v):>6}  {c:>10}  {name}".rstrip())
        else:
            typer.echo(f"labels:    {len(values)} distinct integer values (more than --max-labels {max_labels}; not listed)")


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    main()
