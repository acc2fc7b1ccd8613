"""The pip route: the wheel installs into a clean venv with only the runtime dependencies and renders.

``make test`` builds the wheel once before pytest (``maturin build --release``, on the same target/
as ``maturin develop``, so nothing is compiled twice) and passes its folder in ``VOXRAY_WHEEL_DIR``.
Without it the test builds the wheel itself (a release build of the extension: minutes on a cold
target/). The venv's packages come from the package index (pip's cache, warm after ``make install``,
serves the same wheels).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import venv
import zipfile
from email.parser import Parser
from pathlib import Path

import numpy as np
import pytest

import voxray

ROOT = Path(__file__).resolve().parent.parent
RUNTIME = {"numpy", "simpleitk", "nibabel", "pillow", "typer"}
#: Modules a clean `pip install voxray` must not bring (dev, test, export or viewer dependencies).
NOT_INSTALLED = ("matplotlib", "pytest", "vtk", "pyvista", "napari", "skimage", "trimesh", "anywidget", "zarr", "dask")


def _wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = os.environ.get("VOXRAY_WHEEL_DIR")
    if not folder:
        folder = str(tmp_path_factory.mktemp("wheel"))
        maturin = Path(sys.executable).with_name("maturin")
        subprocess.run([str(maturin), "build", "--release", "--quiet", "-o", folder], cwd=ROOT, check=True,
                       timeout=3600)
    wheels = sorted(Path(folder).glob(f"voxray-{voxray.__version__}-*.whl"), key=lambda p: p.stat().st_mtime)
    assert wheels, f"no voxray-{voxray.__version__} wheel in {folder}"
    return wheels[-1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _wheel(tmp_path_factory)


@pytest.fixture(scope="module")
def clean_venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("venv") / "venv"
    # No pip of its own (ensurepip takes seconds): this interpreter's pip installs into it (--python).
    venv.EnvBuilder(with_pip=False, clear=True).create(root)
    python = root / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
                    "--disable-pip-version-check", str(wheel)], check=True, env=env, timeout=900)
    return root


def _run(venv_root: Path, args: list, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(NO_COLOR="1", TERM="dumb")
    out = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"{args}\n{out.stdout}\n{out.stderr}"
    return out


def test_wheel_holds_the_package_and_only_runtime_requirements(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        meta_name = next(n for n in names if n.endswith(".dist-info/METADATA"))
        meta = Parser().parsestr(z.read(meta_name).decode())
        entry_points = z.read(next(n for n in names if n.endswith(".dist-info/entry_points.txt"))).decode()
    for path in ("voxray/_core.abi3.so", "voxray/colormaps.npz", "voxray/napari/napari.yaml", "voxray/py.typed",
                 "voxray/_core.pyi", "voxray/viewer/static/build-info.json"):
        assert path in names, f"{wheel.name} lacks {path}"
    unconditional = {re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in meta.get_all("Requires-Dist") if "extra ==" not in r}
    assert unconditional == RUNTIME
    assert set(meta.get_all("Provides-Extra")) >= {"export", "viewer", "zarr", "distributed", "napari", "dev"}
    entry_points = entry_points.replace(" ", "")
    assert "[console_scripts]\nvoxray=voxray.cli:main" in entry_points
    assert "[napari.manifest]\nvoxray=voxray.napari:napari.yaml" in entry_points


def test_clean_venv_renders_what_the_repository_renders(clean_venv: Path, tmp_path: Path) -> None:
    python = clean_venv / "bin" / "python"
    code = f"""
import importlib.util, sys
import numpy as np, voxray
assert voxray.__file__.startswith({str(clean_venv)!r}), voxray.__file__
absent = [m for m in {NOT_INSTALLED!r} if importlib.util.find_spec(m) is not None]
assert not absent, f"installed without being asked for: {{absent}}"
ct = voxray.read({str(ROOT / "examples/data/CT_AVM.nii.gz")!r})
img = voxray.render(ct, cmap="viridis", blend="mip", size=(48, 40), elevation=-90, backend="cpu")
np.save(sys.argv[1], np.asarray(img))
"""
    _run(clean_venv, [str(python), "-c", code, str(tmp_path / "mip.npy")], cwd=tmp_path)
    ct = voxray.read(ROOT / "examples/data/CT_AVM.nii.gz")
    expected = np.asarray(voxray.render(ct, cmap="viridis", blend="mip", size=(48, 40), elevation=-90, backend="cpu"))
    got = np.load(tmp_path / "mip.npy")
    np.testing.assert_array_equal(got, expected)
    assert expected[..., :3].std() > 0

    # The command the wheel installs.
    _run(clean_venv, [str(clean_venv / "bin" / "voxray"), "render", str(ROOT / "examples/data/frogtissue.mhd"),
                      "--labels", str(ROOT / "examples/data/colorfile.txt"), "--size", "40x32", "-o", "frog.png"],
         cwd=tmp_path)
    from PIL import Image as PILImage

    with PILImage.open(tmp_path / "frog.png") as png:
        assert png.size == (40, 32) and np.asarray(png)[..., :3].max() > 0


def test_readme_states_the_install_size(clean_venv: Path) -> None:
    site = next((clean_venv / "lib").glob("python3*/site-packages"))
    tooling = {"pip", "setuptools", "_distutils_hack", "distutils-precedence.pth"}
    size = sum(f.stat().st_size for entry in site.iterdir() if entry.name.split("-")[0] not in tooling
               for f in ([entry] if entry.is_file() else entry.rglob("*")) if f.is_file())
    size_mb = size / 1e6
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    stated = re.search(r"`pip install voxray` takes .*?: about (\d+) MB installed", readme, re.S)
    assert stated, "README.md: the install size sentence is gone"
    assert abs(int(stated.group(1)) - size_mb) <= 0.1 * size_mb, f"README says {stated.group(1)} MB; measured {size_mb:.0f} MB"
