#!/usr/bin/env python3
"""Writes python/voxray/colormaps.npz: the colour maps voxray offers without matplotlib.

voxray needs matplotlib only to look colour maps up by name (``cmap="viridis"``), so the few it
offers (the viewer's menu, ``voxray.colormaps.BUNDLED``) are bundled as their 256-entry tables,
taken from matplotlib itself: ``cmap="x"`` gives the same colours with or without matplotlib
installed, and ``tests/test_colormaps.py`` checks the file against the installed matplotlib.
Other names still resolve through matplotlib when it is installed.

Licences of the bundled tables (recorded in the file's ``__licence__`` entry as well):
  - viridis, magma, inferno, plasma: Nathaniel J. Smith, Stefan van der Walt and Eric Firing, CC0
    (public domain dedication);
  - cividis: Jamie R. Nuñez, Christopher R. Anderton and Ryan S. Renslow, CC0 as shipped by matplotlib;
  - turbo: Anton Mikhailov (Google LLC), Apache License 2.0;
  - the others (gray, bone, hot, copper, jet, coolwarm, RdBu, Greens, Reds, Blues; the last four
    from ColorBrewer, Cynthia Brewer, Apache-style licence): matplotlib's, under the Matplotlib
    licence (PSF-based, BSD-compatible), Copyright (c) 2012- Matplotlib Development Team.

Usage: python scripts/make_colormaps.py [OUT]   (needs matplotlib; run it when BUNDLED changes)
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

LICENCE = (
    "Colour tables generated from matplotlib "
    + matplotlib.__version__
    + " by scripts/make_colormaps.py. viridis, magma, inferno, plasma, cividis: CC0. turbo: Apache-2.0 "
    "(Google LLC). gray, bone, hot, copper, jet, coolwarm, RdBu_r, Greens, Reds, Blues: Matplotlib licence "
    "(PSF-based), Copyright (c) 2012- Matplotlib Development Team; Greens/Reds/Blues/RdBu from ColorBrewer "
    "(Cynthia Brewer, Apache-style licence)."
)


def main() -> int:
    from voxray._colormaps import BUNDLED

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "python" / "voxray" / "colormaps.npz"
    tables = {}
    for name in BUNDLED:
        cmap = matplotlib.colormaps[name]
        # The table matplotlib looks colours up in: entry int(x * N) for x in [0, 1), as Colormap.__call__.
        tables[name] = np.asarray(cmap(np.arange(cmap.N)), dtype=np.float64)[:, :3]
    np.savez_compressed(out, __licence__=np.array(LICENCE), **tables)
    print(f"wrote {out} ({len(tables)} tables)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
