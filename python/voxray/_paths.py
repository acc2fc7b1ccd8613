"""What makes a path unsafe to hand to a reader, said once for every reader (images, colour
tables, scene files, transfer-function files)."""

from __future__ import annotations

import errno
import os
import stat
from typing import Optional


def input_problem(path: str, what: str = "file", *, folder_ok: bool = False) -> Optional[str]:
    """Why ``path`` cannot be read safely, or None; FileNotFoundError when it does not exist.

    - SimpleITK's C++ aborts the whole process (``std::logic_error``; in a notebook the kernel
      dies) on a file name that is not valid UTF-8, such as a Latin-1 byte that Python decodes
      as a lone surrogate: refused before any native call, and for every reader alike.
    - A FIFO, a socket or a device is not a file: reading one blocks forever or never ends, so
      only regular files (and, where ``folder_ok``, folders: DICOM series) are read.

    Examples
    --------
    >>> input_problem("/dev/null", "colour table")
    'is a device, not a regular file: voxray reads each colour table from a file'
    """
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        return "the file name is not valid UTF-8, which the readers cannot open; rename the file"
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), path) from None
    except OSError as exc:
        return f"cannot open the {what}: {exc.strerror or exc}"
    if stat.S_ISDIR(mode) and folder_ok:
        return None
    if stat.S_ISREG(mode):
        return None
    kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode)
            else "not a regular file")
    return f"is {kind}, not a regular file: voxray reads each {what} from a file"
