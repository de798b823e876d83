"""The architecture checks of DESIGN.md, run with the tests: the one-direction layers
(import-linter, imports inside functions included) and the type hints of the public modules
(mypy)."""

import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tool(name):
    exe = shutil.which(name, path=os.path.dirname(sys.executable) + os.pathsep
                       + os.environ.get("PATH", ""))
    if exe is None:
        pytest.fail(f"{name} is not installed (pip install -e '.[test]')")
    return exe


def test_import_layers():
    """`lint-imports` keeps every contract of pyproject.toml."""
    res = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert "BROKEN" not in res.stdout and "KEPT" in res.stdout


def test_layers_forbid_an_upward_import(tmp_path):
    """The contract bites: a copy of the package where `tree` imports `render` fails."""
    shutil.copytree(os.path.join(ROOT, "vesselvtk"), tmp_path / "vesselvtk",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(os.path.join(ROOT, "pyproject.toml"), tmp_path / "pyproject.toml")
    with open(tmp_path / "vesselvtk" / "tree.py", "a", encoding="utf-8") as fh:
        fh.write("\n\ndef _upward():\n    from .render import trace  # noqa: F401\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    res = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode != 0
    assert "vesselvtk.tree -> vesselvtk.render" in res.stdout


def test_type_hints():
    """mypy on the package (pyproject.toml [tool.mypy]) finds no error."""
    res = subprocess.run([_tool("mypy")], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
