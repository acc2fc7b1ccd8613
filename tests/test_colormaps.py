"""The bundled colour maps: matplotlib's colours exactly, and no matplotlib needed for them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import voxray
from voxray import _colormaps
from voxray.errors import VoxrayError

PYTHON_DIR = Path(voxray.__file__).resolve().parent.parent


@pytest.mark.parametrize("name", [*_colormaps.BUNDLED, "viridis_r", "gray_r", "RdBu"])
def test_bundled_tables_sample_as_matplotlib(name: str) -> None:
    # Points on and between the table's entries, both ends included, as from_cmap and the viewer take them.
    xs = np.concatenate([np.linspace(0.0, 1.0, 256), np.linspace(0.0, 1.0, 33), [0.3333, 0.999999, 1e-9]])
    expected = matplotlib.colormaps[name](xs)[:, :3]
    if name in _colormaps.BUNDLED:
        np.testing.assert_array_equal(_colormaps.sample(name, xs), expected)
    else:
        # A reversed map is the bundled table backwards; matplotlib evaluates its segments at 1 - x,
        # which rounds differently in the last bit.
        np.testing.assert_allclose(_colormaps.sample(name, xs), expected, rtol=0, atol=1e-15)


def test_from_cmap_matches_matplotlib() -> None:
    tf = voxray.ColorTF.from_cmap("inferno", (-100, 300), n=64)
    xs = np.linspace(0.0, 1.0, 64)
    expected = matplotlib.colormaps["inferno"](xs)[:, :3]
    np.testing.assert_array_equal(np.array(tf.points)[:, 1:4], expected)
    np.testing.assert_allclose(np.array(tf.points)[:, 0], -100 + 400 * xs)


def test_other_names_come_from_matplotlib() -> None:
    assert "twilight" not in _colormaps.BUNDLED
    np.testing.assert_array_equal(_colormaps.table("twilight"),
                                  matplotlib.colormaps["twilight"](np.arange(510))[:, :3])


def test_unknown_name_is_named() -> None:
    with pytest.raises(VoxrayError, match="'no-such-map'"):
        voxray.ColorTF.from_cmap("no-such-map", (0, 1))


def test_renders_without_matplotlib() -> None:
    # matplotlib made unimportable: the bundled maps render, another name says what to install.
    code = """
import sys
sys.modules["matplotlib"] = None
import numpy as np, voxray
vol = voxray.Volume(np.fromfunction(lambda k, j, i: i + j + k, (12, 12, 12), dtype=np.float32))
img = np.asarray(voxray.render(vol, cmap="viridis", size=(24, 24), backend="cpu"))
assert img[..., 3].max() > 0 and img[..., :3].std() > 0, "blank image"
assert "matplotlib" not in [m for m in sys.modules if sys.modules[m] is not None]
try:
    voxray.ColorTF.from_cmap("twilight", (0, 1))
except voxray.VoxrayError as e:
    assert "install matplotlib" in str(e), e
else:
    raise AssertionError("twilight resolved without matplotlib")
print("ok")
"""
    env = {**os.environ, "PYTHONPATH": str(PYTHON_DIR)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_tables_file_names_its_licences() -> None:
    with np.load(Path(_colormaps.__file__).with_name("colormaps.npz")) as npz:
        licence = str(npz["__licence__"])
        assert set(_colormaps.BUNDLED) <= set(npz.files)
    assert "CC0" in licence and "Apache-2.0" in licence and "Matplotlib licence" in licence
