"""The `_core.pyi` stub and the native module agree: every name the stub declares exists, and
every public name the module exports is declared."""

import ast
from pathlib import Path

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
