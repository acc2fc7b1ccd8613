"""The rendered :class:`Image`: numpy out, PNG out, and a notebook picture."""

from __future__ import annotations

import io
import os
from typing import Optional, Sequence, Tuple, Union

import numpy as np

__all__ = ["Image"]

# Rows per band of the conversions (64 rows of 1024 pixels: 1 MiB of float32 RGBA).
_BAND_ROWS = 64

#: Pillow formats that keep an alpha channel; any other gets the opaque picture as RGB, and a
#: transparent image is refused for it rather than written without its alpha.
_ALPHA_FORMATS = ("PNG", "TIFF", "WEBP", "TGA")
_ALPHA_EXTENSIONS = (".png", ".tif", ".webp", ".tga")


class Image:
    """A rendered image.

    ``np.asarray(img)`` is the (H, W, 4) uint8 RGBA picture, rows from the top. With a background
    colour the picture is opaque (the volume composited over the background); with
    ``background=None`` it keeps the volume's alpha (straight, not premultiplied, as PNG wants).

    Attributes
    ----------
    premultiplied : numpy.ndarray
        (H, W, 4) float32, the ray caster's premultiplied RGBA before any background.
    background : (r, g, b) or None
        Background colour in [0, 1], or None for transparent.

    Examples
    --------
    >>> import numpy as np
    >>> img = Image(np.zeros((2, 3, 4), np.float32), background=(0, 0, 1))
    >>> np.asarray(img)[0, 0].tolist()
    [0, 0, 255, 255]
    """

    def __init__(self, premultiplied: np.ndarray, *, background: Optional[Sequence[float]] = (0.0, 0.0, 0.0)):
        self.premultiplied = premultiplied
        self.background = None if background is None else tuple(float(c) for c in background)

    @property
    def width(self) -> int:
        return int(self.premultiplied.shape[1])

    @property
    def height(self) -> int:
        return int(self.premultiplied.shape[0])

    @property
    def shape(self) -> Tuple[int, int, int]:
        return self.premultiplied.shape  # type: ignore[return-value]

    def to_float(self) -> np.ndarray:
        """(H, W, 4) float32 in [0, 1]: over the background when there is one, else straight alpha."""
        out = np.empty(self.premultiplied.shape, np.float32)
        for rows in self._bands():
            self._float_rows(rows, out[rows])
        return out

    @property
    def rgba(self) -> np.ndarray:
        """(H, W, 4) uint8."""
        out = np.empty(self.premultiplied.shape, np.uint8)
        band = np.empty((min(_BAND_ROWS, self.height),) + self.premultiplied.shape[1:], np.float32)
        for rows in self._bands():
            f = band[: rows.stop - rows.start]
            self._float_rows(rows, f)
            np.multiply(f, 255.0, out=f)
            np.round(f, out=f)
            out[rows] = f  # the float-to-uint8 cast astype(np.uint8) makes
        return out

    def _bands(self):
        """Row bands: the conversions work band by band, so that their temporaries stay a few
        hundred KiB (whole-image temporaries were ~50 MiB at 1024², more than the render's)."""
        return (slice(r, min(r + _BAND_ROWS, self.height)) for r in range(0, self.height, _BAND_ROWS))

    def _float_rows(self, rows: slice, out: np.ndarray) -> None:
        """:meth:`to_float` of the rows ``rows`` into ``out``, elementwise as for the whole image."""
        p = self.premultiplied[rows]
        alpha = p[..., 3:4]
        if self.background is not None:
            np.multiply(1.0 - alpha, np.asarray(self.background, np.float32), out=out[..., :3])
            np.add(p[..., :3], out[..., :3], out=out[..., :3])
            out[..., 3] = 1.0
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                out[..., :3] = np.where(alpha > 0, p[..., :3] / np.maximum(alpha, 1e-12), 0.0)
            out[..., 3:4] = alpha
        np.clip(out, 0.0, 1.0, out=out)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        a = self.rgba
        return a if dtype is None else a.astype(dtype)

    def save(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes a PNG (or any format Pillow writes, chosen by the extension), atomically.

        The image is encoded in memory first and then written beside ``path`` and renamed over
        it, so an unknown extension, a format that cannot hold the picture or a failed write
        leaves an existing file as it was. A format without alpha (JPEG, ...) gets the opaque
        picture as RGB; a transparent image (``background=None``) is refused for it, naming the
        formats that keep alpha.

        Raises
        ------
        VoxrayError
            No extension, one Pillow does not write, or a transparent image for a format
            without alpha.

        Examples
        --------
        >>> import os, tempfile, numpy as np
        >>> path = os.path.join(tempfile.mkdtemp(), "out.jpg")
        >>> Image(np.zeros((2, 3, 4), np.float32), background=(1, 1, 1)).save(path)
        >>> Image(np.zeros((2, 3, 4), np.float32), background=None).save(path)
        Traceback (most recent call last):
        ...
        voxray.errors.VoxrayError: ...out.jpg: JPEG keeps no alpha channel and this image is transparent ...
        """
        from ._atomic import write_bytes

        write_bytes(path, self._encode(os.fspath(path)))

    def _encode(self, path: str) -> bytes:
        """The file bytes of :meth:`save` for ``path``'s extension."""
        from PIL import Image as PILImage

        from .errors import VoxrayError

        PILImage.init()
        ext = os.path.splitext(path)[1].lower()
        fmt = PILImage.registered_extensions().get(ext)
        if fmt is None or fmt not in PILImage.SAVE:
            got = f"extension {ext!r}" if ext else "no extension"
            raise VoxrayError(f"{path}: {got} is not an image format voxray writes; use .png, .jpg, .tif, .webp or .bmp")
        picture = PILImage.fromarray(self.rgba)
        if fmt not in _ALPHA_FORMATS:
            if self.background is None:
                raise VoxrayError(
                    f"{path}: {fmt} keeps no alpha channel and this image is transparent (background=None); "
                    f"use {', '.join(_ALPHA_EXTENSIONS)} to keep alpha, or give a background colour"
                )
            picture = picture.convert("RGB")  # opaque: nothing is lost
        buf = io.BytesIO()
        try:
            picture.save(buf, format=fmt)
        except (OSError, KeyError, ValueError) as exc:
            raise VoxrayError(f"{path}: cannot write the image as {fmt} ({exc})") from None
        return buf.getvalue()

    def to_png(self) -> bytes:
        from PIL import Image as PILImage

        buf = io.BytesIO()
        PILImage.fromarray(self.rgba).save(buf, format="PNG")
        return buf.getvalue()

    def _repr_png_(self) -> bytes:
        return self.to_png()

    def __repr__(self) -> str:
        return f"Image({self.width}x{self.height}, background={self.background})"
