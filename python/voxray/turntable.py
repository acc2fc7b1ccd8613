"""Turntable animations: a volume (or anything :func:`voxray.render` draws) spun once around,
written as an animated GIF or an MP4 with imageio."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Sequence, Tuple, Union

import numpy as np

from ._atomic import atomic_path, check_target
from ._engine import _size
from .errors import VoxrayError

__all__ = ["turntable", "TURNTABLE_FORMATS"]

#: Animation formats by extension.
TURNTABLE_FORMATS = {
    ".gif": "animated GIF (Pillow), looping, 256 colours per frame",
    ".mp4": "H.264 MP4 (imageio-ffmpeg), yuv420p: width and height must be even",
}


def _progress(total: int, enabled: Optional[bool], label: str) -> Tuple[Callable[[], None], Callable[[], None]]:
    """(advance, close) of a progress bar on stderr: rich's when available, else typer's."""
    if enabled is None:
        enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not enabled:
        return (lambda: None), (lambda: None)
    try:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    except ImportError:  # typer without rich
        import typer

        bar = typer.progressbar(length=total, label=label, file=sys.stderr)
        bar.__enter__()
        return (lambda: bar.update(1)), (lambda: bar.__exit__(None, None, None))
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                        console=Console(stderr=True))
    progress.start()
    task = progress.add_task(label, total=total)
    return (lambda: progress.advance(task)), progress.stop


def turntable(
    scene: Any,
    path: Union[str, "os.PathLike[str]"],
    *,
    frames: int = 36,
    size: Sequence[int] = (256, 256),
    elevation: float = 20.0,
    azimuth: float = 0.0,
    fps: float = 12.0,
    progress: Optional[bool] = None,
    **render_kwargs: Any,
) -> Path:
    """Renders ``frames`` views at evenly spaced azimuths over 360° and writes a GIF or an MP4.

    Frame ``n`` is ``voxray.render(scene, azimuth=azimuth + 360 * n / frames, elevation=elevation,
    size=size, **render_kwargs)``: VTK's reset camera on the scene's bounds, then the azimuth about
    the view up (+y), then the elevation, so the camera circles the scene's vertical axis at a fixed
    distance and tilt. With ``camera=`` in ``render_kwargs`` the given camera is turned the same way.

    Parameters
    ----------
    scene : Volume, or whatever :func:`voxray.render` accepts as its first argument
        Passed through unchanged.
    path : str or os.PathLike
        ``.gif`` or ``.mp4``. Written atomically: complete, or not at all.
    frames : int
        Number of frames (1-3600); the last is one step short of the first, so the loop is seamless.
    size : (width, height)
        Frame size in pixels. MP4 (H.264, yuv420p) needs even sizes; frames are never rescaled.
    elevation : float
        Camera tilt above the horizontal plane, degrees.
    azimuth : float
        Azimuth of the first frame, degrees.
    fps : float
        Frames per second (GIF frame delays are whole centiseconds, so 12 fps plays as 1/0.08 s).
    progress : bool, optional
        A progress bar on stderr (rich's, or typer's); default: when stderr is a terminal.
    **render_kwargs
        Anything else :func:`voxray.render` takes (``labels``, ``cmap``, ``range``, ``blend``,
        ``shade``, ``background``, ``camera``...). ``background=None`` is composited over black:
        GIF and MP4 frames here are opaque.

    Returns
    -------
    Path
        The file written.

    Notes
    -----
    Pillow stores identical consecutive frames once (with their delays added), so a scene that
    looks the same from every side gives a GIF with fewer frames than rendered; MP4 keeps them all.

    Examples
    --------
    >>> import numpy as np, voxray, tempfile, os
    >>> a = np.zeros((16, 16, 16), np.uint8); a[4:12, 4:8, 2:14] = 200; a[4:8, 8:12, 2:6] = 100
    >>> out = voxray.turntable(voxray.Volume(a), os.path.join(tempfile.mkdtemp(), "spin.gif"),
    ...                        frames=8, size=(32, 32), cmap="viridis")
    >>> import imageio.v3 as iio
    >>> iio.imread(out, index=None).shape[:3]
    (8, 32, 32)
    """
    import voxray  # the package's render, whatever it has been extended to draw

    path = Path(os.fspath(path))
    ext = path.suffix.lower()
    if ext not in TURNTABLE_FORMATS:
        got = f"extension {ext!r}" if ext else "no extension"
        raise VoxrayError(f"{path}: {got} is not a supported animation format; use one of {', '.join(TURNTABLE_FORMATS)}")
    if isinstance(frames, (bool, np.bool_)) or not isinstance(frames, (int, np.integer)) or not 1 <= frames <= 3600:
        raise VoxrayError(f"frames={frames!r} must be an integer in 1..3600")
    w, h = _size(size)
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise VoxrayError(f"fps={fps!r} must be a number > 0") from None
    if not (math.isfinite(fps) and fps > 0):
        raise VoxrayError(f"fps={fps} must be a number > 0")
    if ext == ".mp4" and (w % 2 or h % 2):
        raise VoxrayError(f"{path}: MP4 (H.264, yuv420p) needs an even width and height; got {w}x{h}")
    check_target(path)
    try:
        import imageio.v2 as iio2
        import imageio.v3 as iio3
    except ImportError:
        raise VoxrayError("turntable needs imageio: pip install imageio imageio-ffmpeg (or 'voxray[export]')") from None
    if ext == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise VoxrayError("MP4 output needs imageio-ffmpeg: pip install imageio-ffmpeg") from None

    def frame_images() -> Iterator[np.ndarray]:
        for n in range(frames):
            img = voxray.render(scene, azimuth=float(azimuth) + 360.0 * n / frames, elevation=float(elevation),
                                size=(w, h), **render_kwargs)
            premultiplied = np.asarray(img.premultiplied, dtype=np.float32)
            background = getattr(img, "background", None)
            rgb = premultiplied[..., :3]
            if background is not None:
                rgb = rgb + (1.0 - premultiplied[..., 3:4]) * np.asarray(background, np.float32)
            yield np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)

    advance, close = _progress(frames, progress, f"turntable {path.name}")
    try:
        with atomic_path(path) as tmp:
            if ext == ".gif":
                with iio3.imopen(tmp, "w", plugin="pillow", extension=".gif") as writer:
                    for frame in frame_images():
                        writer.write(frame, is_batch=False, duration=1000.0 / fps, loop=0)
                        advance()
            else:
                writer = iio2.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                         pixelformat="yuv420p", macro_block_size=2, quality=8)
                try:
                    for frame in frame_images():
                        writer.append_data(frame)
                        advance()
                finally:
                    writer.close()
    finally:
        close()
    return path
