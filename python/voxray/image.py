"""The rendered :class:`Image`: numpy out, PNG out, and a notebook picture."""

from __future__ import annotations

import io
import os
from typing import Optional, Sequence, Tuple, Union

import numpy as np

__all__ = ["Image"]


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
        p = self.premultiplied
        alpha = p[..., 3:4]
        if self.background is not None:
            rgb = p[..., :3] + (1.0 - alpha) * np.asarray(self.background, np.float32)
            return np.concatenate([rgb, np.ones_like(alpha)], axis=-1).clip(0.0, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            rgb = np.where(alpha > 0, p[..., :3] / np.maximum(alpha, 1e-12), 0.0)
        return np.concatenate([rgb, alpha], axis=-1).clip(0.0, 1.0).astype(np.float32)

    @property
    def rgba(self) -> np.ndarray:
        """(H, W, 4) uint8."""
        return np.round(self.to_float() * 255.0).astype(np.uint8)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        a = self.rgba
        return a if dtype is None else a.astype(dtype)

    def save(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes a PNG (or any format Pillow knows from the extension)."""
        from PIL import Image as PILImage

        PILImage.fromarray(self.rgba, mode="RGBA").save(os.fspath(path))

    def to_png(self) -> bytes:
        from PIL import Image as PILImage

        buf = io.BytesIO()
        PILImage.fromarray(self.rgba, mode="RGBA").save(buf, format="PNG")
        return buf.getvalue()

    def _repr_png_(self) -> bytes:
        return self.to_png()

    def __repr__(self) -> str:
        return f"Image({self.width}x{self.height}, background={self.background})"
