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


@pytest.fixture
def samples(tmp_path):
    """Copies of the shipped surfaces (a command must never change its inputs)."""
    from vesselvtk.samples import sample_path

    out = {}
    for name in ("tumours.vtp", "access_path.vtp", "liver_surface.vtp"):
        out[name.split(".")[0].split("_")[0]] = tmp_path / name
        shutil.copy(sample_path(name), tmp_path / name)
    return out


def test_bad_requests_get_one_line_and_exit_2(capsys, swc, tmp_path, samples):
    tum, path, liver = samples["tumours"], samples["access"], samples["liver"]
    before = {p: p.read_bytes() for p in samples.values()}
    single = tmp_path / "single.swc"
    single.write_text("1 1 0 0 0 1 -1\n")
    (tmp_path / "folder.png").mkdir()
    cases = [
        (("risk", swc, "--surface", tum, "-o", tum), "is an input"),
        (("risk", swc, "--path", path, "-o", path.with_suffix(".vtp")), "is an input"),
        (("risk", swc, "--surface", path), "has no polygons"),
        (("risk", swc, "--surface", tum, "--top", -1), "--top must be >= 0"),
        (("risk", swc, "--surface", tum, "--margin", "nan"), "--margin must be a finite"),
        (("risk", single, "--surface", tum), "has no edges"),
        (("risk", swc, "--surface", tum, "--organ", liver, "--carve", tmp_path / "c.png",
          "--size", 0, 10), "--size must be between"),
        (("render", swc, "-o", "/proc/x.png"), "cannot write in /proc"),
        (("render", swc, "-o", tmp_path / "folder.png"), "is a folder"),
        (("render", swc, "-o", tmp_path / "z.png", "--zoom", "nan"), "--zoom must be a finite"),
        (("render", swc, "-o", tmp_path / "z.png", "--azimuth", "inf"), "--azimuth must be"),
        (("sdf", swc, "-o", "/proc/x.vti"), "cannot write"),
        (("convert", swc, "/proc/x.vtp"), "cannot write"),
        (("compare", swc, "--write", "/proc/cmp"), "cannot write"),
        (("layout", single, "-o", tmp_path / "s.png"), "has no edges"),
        (("demo", "-o", tmp_path / "d.png", "--size", 100000), "--size must be between"),
        (("view", swc, "--size", 100000, 100000, "--screenshot", tmp_path / "v.png"),
         "--size must be between"),
        (("view", swc, "--color-by", "surface", "--screenshot", tmp_path / "v.png"),
         "--color-by surface needs --surface"),
        (("view", swc, "--organ", path, "--screenshot", tmp_path / "v.png"),
         "the organ has no polygons"),
        (("serve", "--size", 100000), "--size must be between"),
    ]
    for argv, message in cases:
        code, out, err = run(capsys, *argv)
        assert code == 2, (argv, out, err)
        lines = [x for x in err.splitlines() if x.startswith("vesselvtk ")]
        assert lines and message in lines[-1], (argv, err)
        assert "Traceback" not in err, (argv, err)
    assert not (tmp_path / "z.png").exists() and not (tmp_path / "c.png").exists()
    assert {p: p.read_bytes() for p in samples.values()} == before


def test_a_closed_pipe_stops_quietly():
    # `vesselvtk risk ... | head -1`: the 1000 lines outgrow the pipe's buffer after head
    # has gone; no BrokenPipeError traceback
    from vesselvtk.samples import sample_path

    cmd = (f"{sys.executable} -m vesselvtk.cli risk {sample_path('liver_portal.swc')} "
           f"--surface {sample_path('tumours.vtp')} --margin 1000 --top 1000 | head -1")
    res = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=300)
    assert res.stdout.startswith("1000 of 1000 edges at risk"), res
    assert "Traceback" not in res.stderr and "Error" not in res.stderr, res.stderr
