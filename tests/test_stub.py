"""The `_core.pyi` stub and the native module agree: every name the stub declares exists, every
public name the module exports is declared, and (mypy's stubtest) every function's, method's and
constructor's parameters (names, kinds, defaults) match the module's."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import voxray
from voxray import _core

STUB = Path(voxray.__file__).with_name("_core.pyi")


def _declared():
    tree = ast.parse(STUB.read_text())
    names = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            members = set()
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    members.add(item.name)
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                    members.add(item.target.id)
            names[node.name] = members
        elif isinstance(node, ast.FunctionDef):
            names[node.name] = None
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = None
    return names


def test_stub_names_exist_in_module():
    for name, members in _declared().items():
        assert hasattr(_core, name), f"_core.pyi declares {name}, which _core lacks"
        for member in members or ():
            if member != "__init__":
                assert hasattr(getattr(_core, name), member), f"_core.pyi declares {name}.{member}, which _core lacks"


def test_module_exports_are_declared():
    declared = _declared()
    public = {n for n in dir(_core) if not n.startswith("_")} | {"__version__"}
    assert public - set(declared) == set(), f"undeclared in _core.pyi: {sorted(public - set(declared))}"


def test_stub_signatures_match_the_module(tmp_path):
    """``python -m mypy.stubtest voxray._core``: generic, it compares whatever the module and the
    stub hold (PyO3 gives each function and class its text signature), so a changed binding fails
    here until the stub follows."""
    pytest.importorskip("mypy.stubtest", reason="mypy is in the dev dependencies (make install)")
    package_root = str(Path(voxray.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([package_root, os.environ.get("PYTHONPATH", "")]),
               MYPYPATH=package_root)
    proc = subprocess.run([sys.executable, "-m", "mypy.stubtest", "voxray._core", "--concise"],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, f"_core.pyi differs from the built module:\n{proc.stdout}{proc.stderr}"
