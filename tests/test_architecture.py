"""The package's shape: layers, private names, and what ``import varplan_pin`` loads."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "varplan_pin"
HEAVY = ("casadi", "meshcat", "matplotlib", "trimesh", "yourdfpy", "dask", "toppra", "ompl")


def test_import_loads_no_heavy_optional_library():
    code = f"import sys, varplan_pin; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _private_imports() -> list[str]:
    """``from other.module import _name`` in package code, across modules."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        here = _module_name(path)
        package = here if path.name == "__init__.py" else here.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom) or not node.module:
                continue
            if not node.module.startswith("varplan_pin"):
                continue
            for alias in node.names:
                if not alias.name.startswith("_") or alias.name.startswith("__"):
                    continue
                # A private submodule of the importing module's own package
                # (a compiled extension beside its wrapper) is fine.
                if node.module == package:
                    continue
                found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {alias.name}")
    return found


def test_no_private_name_is_imported_across_modules():
    assert _private_imports() == []


def test_the_layers_contract_holds():
    lint = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    if not Path(lint).exists():
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    out = subprocess.run([lint, "--no-cache"], capture_output=True, text=True, cwd=PACKAGE.parent)
    assert out.returncode == 0, out.stdout[-2000:]
