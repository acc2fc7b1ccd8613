"""The Rust core's module structure: no import cycle among its modules, no over-long source file.

Runs scripts/check_core_cycles.py (also run by `make lint`) on the real tree, and on small fake
trees to show that it finds what it is meant to find.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "check_core_cycles.py"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=False)


def write_tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_core_has_no_import_cycle_and_no_overlong_file() -> None:
    result = run(str(ROOT / "crates" / "voxray-core" / "src"), "--lines-root", str(ROOT / "crates"))
    assert result.returncode == 0, result.stderr


def test_a_cycle_between_top_level_modules_is_found(tmp_path: Path) -> None:
    src = write_tree(
        tmp_path / "src",
        {
            "lib.rs": "pub mod a;\npub mod b;\npub mod c;\n",
            "a.rs": "use crate::b::Thing;\n",
            "b.rs": "// crate::a::nothing, in a comment, is no edge\npub fn f() { crate::c::g() }\n",
            "c/mod.rs": "pub mod inner;\n",
            "c/inner.rs": "use crate::a::Other;\n",
        },
    )
    result = run(str(src))
    assert result.returncode == 1
    assert "import cycle: a -> b -> c -> a" in result.stderr


def test_an_acyclic_tree_passes_and_comments_are_not_edges(tmp_path: Path) -> None:
    src = write_tree(
        tmp_path / "src",
        {
            "lib.rs": "pub mod a;\npub mod b;\n",
            "a.rs": "use crate::b::Thing;\n",
            "b.rs": "/// See [`crate::a::Thing`].\npub struct Thing;\n/* crate::a::x */\n",
        },
    )
    result = run(str(src))
    assert result.returncode == 0, result.stderr


def test_a_cycle_between_the_files_of_a_folder_module_is_found(tmp_path: Path) -> None:
    src = write_tree(
        tmp_path / "src",
        {
            "lib.rs": "pub mod render;\n",
            "render/mod.rs": "pub mod ray;\npub mod shade;\nuse ray::Span;\n",
            "render/ray.rs": "use super::shade::light;\n",
            "render/shade.rs": "use crate::render::ray::Span;\n",
        },
    )
    result = run(str(src))
    assert result.returncode == 1
    assert "render/ray -> render/shade -> render/ray" in result.stderr


def test_a_long_file_needs_a_reason(tmp_path: Path) -> None:
    crates = tmp_path / "crates"
    write_tree(crates, {"x/src/lib.rs": "pub mod long;\n", "x/src/long.rs": "fn f() {}\n" * 801})
    src = str(crates / "x" / "src")
    result = run(src, "--lines-root", str(crates))
    assert result.returncode == 1
    assert "long.rs: 801 lines" in result.stderr
    (crates / "x" / "src" / "long.rs").write_text("//! Long because: one table.\n" + "fn f() {}\n" * 801)
    assert run(src, "--lines-root", str(crates)).returncode == 0


def test_no_bench_script_shadows_an_installed_module():
    """bench/ goes on sys.path (the probes insert it), and a spawned Dask worker inherits that
    path: a bench/distributed.py once made every worker import it as the `distributed` package."""
    import importlib.util

    bench = Path(__file__).resolve().parents[1] / "bench"
    shadowing = [p.name for p in sorted(bench.glob("*.py"))
                 if importlib.util.find_spec(p.stem) is not None
                 and bench not in Path(importlib.util.find_spec(p.stem).origin or "/").resolve().parents]
    assert not shadowing, f"bench scripts named like installed modules: {shadowing}"
