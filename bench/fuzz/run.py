"""Coverage-guided fuzzing of voxray's parsers with atheris (libFuzzer for Python).

Usage::

    .venv/bin/python bench/fuzz/run.py TARGET [-runs=1000000] [-max_total_time=SECONDS] [libFuzzer flags]
    .venv/bin/python bench/fuzz/run.py --list

Each target (``bench/fuzz/targets.py``) starts from its seed corpus in ``tests/fuzz_corpus/TARGET``
(real files: the repository's colour tables and scene files) and a scratch copy of it grows as
atheris finds new coverage. An input that breaks the oracle (anything but a result or a clear
``VoxrayError``) stops the run with the input saved as ``crash-*`` in the working folder; it then
becomes a file of ``tests/fuzz_corpus/TARGET/`` so that ``tests/test_fuzz.py`` replays it forever.
Results are recorded in ``bench/RESULTS.md`` ("Fuzzing").
"""

from __future__ import annotations

import contextlib
import io
import shutil
import sys
import tempfile
from pathlib import Path

import atheris

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

with atheris.instrument_imports(include=["voxray"]):
    import voxray  # noqa: F401 - instrumented for coverage
    import voxray.cli  # noqa: F401
    import voxray.colortables  # noqa: F401
    import voxray.scene  # noqa: F401
    import voxray.transfer  # noqa: F401

import targets  # noqa: E402


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        raise SystemExit(0)
    if sys.argv[1] == "--list":
        print("\n".join(targets.TARGETS))
        raise SystemExit(0)
    name = sys.argv[1]
    if name not in targets.TARGETS:
        raise SystemExit(f"error: unknown target {name!r}; one of: {', '.join(targets.TARGETS)}")
    corpus = Path(tempfile.mkdtemp(prefix=f"voxray-corpus-{name}-"))
    seeds = targets.CORPUS / name
    if seeds.is_dir():
        for f in seeds.iterdir():
            shutil.copy(f, corpus / f.name)

    def one(data: bytes) -> None:
        with contextlib.redirect_stderr(io.StringIO()):
            targets.check(name, data)

    atheris.Setup([sys.argv[0], *sys.argv[2:], str(corpus)], one)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
