"""The one way voxray writes a file: into a temporary file beside the target, flushed to disk,
then renamed over the target (``os.replace``), so that a failure at any point, an exception, a
full disk or an unsupported format, leaves the old file byte for byte (or no file) and no
temporary behind.

Every output goes through here: rendered images (:meth:`voxray.Image.save`), turntables, point
clouds and meshes, colour tables, scene files and volumes (:func:`voxray.io.write_image`).

* :func:`atomic_path` yields a temporary path (same folder, same extension, so that writers that
  choose the format by the name still do) for a writer that wants a file name;
* :func:`atomic_paths` does the same for several targets that succeed or fail together;
* :func:`atomic_open` yields an open file object;
* :func:`atomic_folder` yields a path with the target's own name inside a temporary folder, for
  writers that write several files named after the target (a MetaImage ``.mhd`` and its
  ``.raw``); every file they write is renamed into the target's folder;
* :func:`write_bytes` / :func:`write_text` write data already in memory.

A temporary file is hidden (``.name.<random>.tmp.ext``).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from pathlib import Path
from typing import IO, Any, Iterator, List, Sequence, Union

from .errors import VoxrayError

__all__ = ["check_target", "atomic_path", "atomic_paths", "atomic_open", "atomic_folder", "write_bytes", "write_text",
           "MissingFolderError"]

PathLike = Union[str, "os.PathLike[str]"]


class MissingFolderError(VoxrayError, FileNotFoundError):
    """The folder to write into does not exist (a :class:`VoxrayError` and a ``FileNotFoundError``)."""

    def __init__(self, target: Path, folder: Path):
        self.message = f"{target}: the folder to write into, {folder}, does not exist"
        super().__init__(self.message)

    def __str__(self) -> str:
        return self.message


def check_target(target: PathLike) -> None:
    """Raises the error a write to ``target`` would (missing folder, a folder named), so that a
    writer can fail before its expensive work."""
    target = Path(os.fspath(target))
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise MissingFolderError(target, folder)
    if target.is_dir():
        raise VoxrayError(f"{target}: is a folder; give a file name to write to")


def _new_temp(target: Path) -> Path:
    """An empty hidden file beside ``target`` (same extension), created exclusively, with the
    permissions a new file normally gets."""
    for _ in range(100):
        tmp = target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
        except FileExistsError:
            continue
        return tmp
    raise VoxrayError(f"{target}: could not create a temporary file in {target.parent}")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_paths(targets: Sequence[PathLike]) -> Iterator[List[Path]]:
    """Temporary paths for ``targets``, renamed onto them when the block succeeds (all of them,
    after every one is written) and removed when it raises.

    Examples
    --------
    >>> import os, tempfile
    >>> folder = tempfile.mkdtemp()
    >>> with atomic_paths([os.path.join(folder, "a.txt"), os.path.join(folder, "b.txt")]) as (a, b):
    ...     _ = a.write_text("A"), b.write_text("B")
    >>> sorted(os.listdir(folder))
    ['a.txt', 'b.txt']
    """
    paths = [Path(os.fspath(t)) for t in targets]
    temps: List[Path] = []
    try:
        for p in paths:
            check_target(p)
            temps.append(_new_temp(p))
        yield temps
        for tmp in temps:
            _fsync(tmp)
        for tmp, final in zip(temps, paths):
            os.replace(tmp, final)
    except BaseException:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_path(target: PathLike) -> Iterator[Path]:
    """A temporary path beside ``target`` (same extension) that replaces ``target`` when the
    block succeeds; removed when it raises.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "out.txt")
    >>> with atomic_path(path) as tmp:
    ...     _ = tmp.write_text("new")
    >>> import pathlib
    >>> pathlib.Path(path).read_text()
    'new'
    """
    with atomic_paths([target]) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_open(target: PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """An open file (``mode`` ``"w"`` or ``"wb"``, ``kwargs`` to :func:`open`) that replaces
    ``target`` when the block succeeds.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "out.bin")
    >>> with atomic_open(path, "wb") as f:
    ...     _ = f.write(b"\\x00\\x01")
    >>> os.path.getsize(path)
    2
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes a new file: mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(target) as tmp:
        with open(tmp, mode, **kwargs) as f:
            yield f


@contextlib.contextmanager
def atomic_folder(target: PathLike) -> Iterator[Path]:
    """A path with ``target``'s own name inside a hidden temporary folder beside it; when the
    block succeeds, every file written into that folder is renamed into ``target``'s folder (the
    target last), so that the files a writer names after the target (``x.mhd`` and ``x.raw``)
    keep the names they refer to each other by. The temporary folder is removed either way.
    """
    path = Path(os.fspath(target))
    check_target(path)
    tmpdir = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    tmpdir.mkdir()
    try:
        inner = tmpdir / path.name
        yield inner
        written = sorted(p for p in tmpdir.iterdir() if p.is_file())
        if inner not in written:
            raise VoxrayError(f"{path}: the writer did not write the file")
        for p in written:
            _fsync(p)
        for p in [p for p in written if p != inner] + [inner]:
            os.replace(p, path.with_name(p.name))
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def write_bytes(target: PathLike, data: bytes) -> None:
    """Writes ``data`` to ``target`` atomically."""
    with atomic_open(target, "wb") as f:
        f.write(data)


def write_text(target: PathLike, text: str, *, encoding: str = "utf-8") -> None:
    """Writes ``text`` to ``target`` atomically (no newline translation)."""
    with atomic_open(target, "w", encoding=encoding, newline="") as f:
        f.write(text)
