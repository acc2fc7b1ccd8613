"""Exceptions raised by voxray.

All voxray errors derive from :class:`VoxrayError`, which is a
:class:`ValueError`, so generic callers that catch ``ValueError`` also catch
them.  Errors about a file always name the file in their message (and the
line, field and offending value where that makes sense).

Examples
--------
>>> from voxray.errors import ColorFileError
>>> err = ColorFileError("labels.txt", 3, "R value '300' is not an integer in 0..255")
>>> str(err)
"labels.txt, line 3: R value '300' is not an integer in 0..255"
>>> err.line
3
"""

from __future__ import annotations

import os
from typing import Optional, Union

__all__ = ["VoxrayError", "ImageReadError", "ColorFileError", "VoxrayWarning", "RenderCancelled"]

PathLike = Union[str, "os.PathLike[str]"]


class VoxrayError(ValueError):
    """Base class of all voxray errors (a :class:`ValueError`)."""


class RenderCancelled(Exception):
    """A render was stopped by its :class:`voxray.CancelToken` before the image was finished.

    Not a :class:`VoxrayError`: nothing was wrong with the input, and code that catches
    ``ValueError`` for bad input should not swallow a cancellation.

    Examples
    --------
    >>> import numpy as np, voxray
    >>> token = voxray.CancelToken()
    >>> token.cancel()
    >>> try:
    ...     voxray.render(voxray.Volume(np.ones((8, 8, 8), np.float32)), size=(16, 16), cancel=token)
    ... except voxray.RenderCancelled as e:
    ...     print(e)
    cancelled: the render was stopped before the image was finished
    """


class ImageReadError(VoxrayError):
    """An image file or DICOM folder could not be read or is not a usable volume.

    The message's first line is short: ``"<path>: <what went wrong>"``.  Any
    low-level detail (for example the ITK error text) follows on later lines.

    Parameters
    ----------
    path : str or os.PathLike
        The file or folder that could not be read.
    reason : str
        One-line description of what went wrong.
    detail : str, optional
        Extra (multi-line) detail, appended after the first line.

    Attributes
    ----------
    path : str
        The file or folder that could not be read.
    reason : str
        The one-line reason (without the path).
    detail : str or None
        Low-level detail, if any.

    Examples
    --------
    >>> err = ImageReadError("head.mha", "unknown or unsupported image format")
    >>> str(err)
    'head.mha: unknown or unsupported image format'
    """

    def __init__(self, path: PathLike, reason: str, detail: Optional[str] = None):
        self.path = os.fspath(path)
        self.reason = reason
        self.detail = detail
        message = f"{self.path}: {reason}"
        if detail:
            message += "\n" + detail
        super().__init__(message)

    def __reduce__(self):  # keep pickling working with the custom signature
        return (type(self), (self.path, self.reason, self.detail))


class ColorFileError(VoxrayError):
    """A label colour file is malformed.

    The message reads ``"<path>, line <n>: <reason>"`` (or ``"<path>: <reason>"``
    when the problem is not tied to one line, e.g. an empty file).

    Parameters
    ----------
    path : str or os.PathLike
        The colour file.
    line : int or None
        1-based line number of the offending line, or ``None``.
    reason : str
        What is wrong, naming the field and value where relevant.

    Attributes
    ----------
    path : str
        The colour file.
    line : int or None
        1-based line number, or ``None`` when not tied to a line.
    reason : str
        The reason (without path and line).

    Examples
    --------
    >>> ColorFileError("lut.txt", None, "no label entries").line is None
    True
    """

    def __init__(self, path: PathLike, line: Optional[int], reason: str):
        self.path = os.fspath(path)
        self.line = line
        self.reason = reason
        where = self.path if line is None else f"{self.path}, line {line}"
        super().__init__(f"{where}: {reason}")

    def __reduce__(self):
        return (type(self), (self.path, self.line, self.reason))


class VoxrayWarning(UserWarning):
    """Input that voxray reads as written but that is very likely not what was meant (e.g. a
    colour file whose every colour component is 0 or 1: 0-255 values that draw near black)."""
