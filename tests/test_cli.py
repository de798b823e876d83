"""The command line: outputs, and one clear line with exit status 2 on bad input."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest

import vesselvtk as vv
from vesselvtk.cli import main

SWC = """# a small tree
1 1 0 0 0 2.0 -1
2 3 0 0 10 1.5 1
3 3 -5 0 15 1.0 2
4 3 5 0 15 1.0 2
5 3 8 0 20 0.5 4
"""


@pytest.fixture
def swc(tmp_path):
    path = tmp_path / "tree.swc"
    path.write_text(SWC)
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_info(capsys, swc):
    code, out, _ = run(capsys, "info", swc)
    assert code == 0
    assert "nodes      5   edges 4" in out
    assert "radius     0.5 .. 2" in out
    assert "branches   3" in out


def test_convert_round_trip(capsys, swc, tmp_path):
    for suffix in (".vtp", ".json", ".swc"):
        out_path = tmp_path / f"copy{suffix}"
        code, out, _ = run(capsys, "convert", swc, out_path)
        assert code == 0 and "wrote" in out
        back = vv.read_tree(out_path)
        ref = vv.read_tree(swc)
        np.testing.assert_allclose(back.points, ref.points)
        np.testing.assert_allclose(back.radii, ref.radii)
        assert back.parents.tolist() == ref.parents.tolist()


def test_refuses_to_overwrite_input(capsys, swc):
    before = swc.read_bytes()
    code, _, err = run(capsys, "convert", swc, swc)
    assert code == 2 and "refusing to overwrite" in err
    code, _, err = run(capsys, "layout", swc, "-o", swc)
    assert code == 2
    assert swc.read_bytes() == before


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("1 1 0 0 0 1 -1\n2 1 0 0 1 1 7\n", "bad.swc:2:"),
        ("1 1 0 0 0 1 -1\n2 1 0 zero 1 1 1\n", "bad.swc:2:"),
        ("1 1 0 0 0 1 -1\n1 1 0 0 1 1 1\n", "bad.swc:2:"),
    ],
)
def test_bad_file_gives_one_line(capsys, tmp_path, text, needle):
    path = tmp_path / "bad.swc"
    path.write_text(text)
    code, out, err = run(capsys, "info", path)
    assert code == 2
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert needle in err


def test_missing_file_and_bad_suffix(capsys, tmp_path, swc):
    code, _, err = run(capsys, "info", tmp_path / "nope.swc")
    assert code == 2 and "no such file" in err
    code, _, err = run(capsys, "convert", swc, tmp_path / "out.xyz")
    assert code == 2 and "unsupported suffix" in err
    code, _, err = run(capsys, "layout", swc, "-o", tmp_path / "l.png", "--weights", "distance")
    assert code == 2 and "--point" in err


def test_layout_png_and_vtp(capsys, swc, tmp_path):
    png = tmp_path / "l.png"
    code, out, _ = run(capsys, "layout", swc, "-o", png, "--radial")
    assert code == 0 and png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    vtp = tmp_path / "l.vtp"
    code, _, _ = run(capsys, "layout", swc, "-o", vtp, "--weights", "distance", "--point", "0", "0", "0")
    assert code == 0
    import pyvista as pv

    graph = pv.read(vtp)
    assert sorted(set(graph.cell_data["segment"].tolist())) == [1, 2, 3, 4]


def test_demo_writes_png(capsys, tmp_path):
    out = tmp_path / "demo.png"
    code, text, err = run(capsys, "demo", "-o", out)
    assert code == 0 and str(out.resolve()) in text
    assert out.read_bytes()[:4] == b"\x89PNG"
    # the wait of a first run (kernel compiles) is announced before it, on stderr
    assert err.startswith("vesselvtk demo: building the linked views") and "compiles" in err


def test_entry_point_help():
    exe = shutil.which("vesselvtk")
    cmd = [exe] if exe else [sys.executable, "-m", "vesselvtk.cli"]
    out = subprocess.run([*cmd, "--help"], capture_output=True, text=True, check=True).stdout
    for command in ("info", "convert", "layout", "sdf", "demo"):
        assert command in out


def test_compare_prints_table(capsys, swc, tmp_path):
    code, out, _ = run(capsys, "compare", swc, "--resolution", "40", "--write", tmp_path / "cmp")
    assert code == 0
    assert "convolution" in out and "|d| median" in out
    assert (tmp_path / "cmp_convolution.vtp").exists() and (tmp_path / "cmp_sdf.vtp").exists()


def test_sdf_command(capsys, swc, tmp_path):
    out_path = tmp_path / "tree.vti"
    code, out, _ = run(capsys, "sdf", swc, "-o", out_path, "--resolution", "40")
    assert code == 0 and "wrote" in out
    import pyvista as pv

    img = pv.read(out_path)
    assert img.point_data["sdf"].min() < 0 < img.point_data["sdf"].max()
    code, _, err = run(capsys, "sdf", swc, "-o", tmp_path / "big.vti", "--resolution", "200000")
    assert code == 2 and "GiB" in err and not (tmp_path / "big.vti").exists()
