"""The README's Python examples run as written (in a scratch folder holding the shipped
samples, without a display: windows render off screen and return)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _blocks():
    return re.findall(r"```python\n(.*?)```", (REPO / "README.md").read_text(), re.S)


def _run(code, tmp_path):
    (tmp_path / "sample_trees").symlink_to(REPO / "sample_trees")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    prelude = "import pyvista\npyvista.OFF_SCREEN = True\n"
    res = subprocess.run([sys.executable, "-c", prelude + code], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    return res


def test_there_are_three_examples():
    assert len(_blocks()) == 3


def test_using_it_and_linked_views(tmp_path):
    using, linked, _ = _blocks()
    # the linked-views block goes on from the first one's tree, tumour and needle; x, y a
    # pixel and edge an edge id
    check = ("\nassert 'at_risk' in risk.keys() and filled.shape == (256, 256)\n"
             "assert gbuf.dimensions[:2] == (512, 512) and 'rgba' in img.point_data\n")
    linked = "x, y, edge = 128, 256, 5\n" + linked
    _run(using + check + linked, tmp_path)
    for name in ("out.vtp", "vessels.stl", "tree.png", "out.png"):
        assert (tmp_path / name).stat().st_size > 0, name


def test_clinical_distance_fields(tmp_path):
    *_, clinical = _blocks()
    check = (
        "\nimport numpy as np\n"
        "seg = np.asarray(g['segment'])\n"
        "assert (seg == -3).any() and (seg >= 0).any() and (seg == -4).any(), np.unique(seg)\n"
        "assert rgba.shape == (512, 512, 4)\n")
    _run(clinical + check, tmp_path)
