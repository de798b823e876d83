"""``vesselvtk serve`` (issue 14) in a real browser: Debian's chromium driven by Playwright.

The server runs as ``vesselvtk serve`` in a subprocess on 127.0.0.1 and a free port (small
views and SDF to keep the run short), the page is opened in headless chromium; the tests
click a 2D edge at its known position (``/api/edges``), drag the 3D view, move the risk
threshold, upload a bad and a good file, reload a URL with a state in it, and check that
two tabs keep their own selection. The server is a trame app: the page reaches it through
trame's client (``window.trame``), the tests through the page and the two plain HTTP
routes ``/api/edges`` and ``/api/health``. They skip where chromium, Playwright or trame
are missing, except with ``CI=true`` (then they fail).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from vesselvtk.app.state import StateError, ViewState

CI = os.environ.get("CI", "").lower() == "true"
CHROMIUM = os.environ.get("VESSELVTK_CHROMIUM") or shutil.which("chromium") or \
    shutil.which("chromium-browser")
TIMEOUT_MS = 60_000


def _need(ok, why):
    if ok:
        return
    if CI:
        pytest.fail(f"CI=true but {why}")
    pytest.skip(why)


# -- the URL state (no browser) ------------------------------------------------------------
def test_state_round_trip_and_errors():
    s = ViewState(file="tree.swc", camera=(1.5, -2, 300, 0, 0, 0, 0, 0, 1, 30),
                  selection=(4, 17), pattern="grid", color_by="radius", mode="linear",
                  threshold=2.25, tumours=False, path=True)
    q = s.to_query()
    assert "sel=4,17" in q and "cam=1.5,-2,300,0,0,0,0,0,1,30" in q
    assert ViewState.from_query("?" + q) == s
    base = ViewState(file="x.swc", pattern="hatch")
    assert ViewState.from_query("sel=3", base) == ViewState(file="x.swc", pattern="hatch",
                                                            selection=(3,))
    with pytest.raises(StateError, match="URL key cam: expected 10 numbers, got 3"):
        ViewState.from_query("cam=1,2,3")
    with pytest.raises(StateError, match="URL key pattern: 'dots' is not one of"):
        ViewState.from_query("pattern=dots")
    with pytest.raises(StateError, match="URL key sel: not edge ids"):
        ViewState.from_query("sel=a,b")
    with pytest.raises(StateError, match="URL key thr: must be finite"):
        ViewState.from_query("thr=inf")
    with pytest.raises(StateError, match="URL key tumours: expected 0 or 1"):
        ViewState.from_query("tumours=yes")


def test_cli_serve_usage_errors(tmp_path, capsys):
    from vesselvtk.cli.main import main

    assert main(["serve", str(tmp_path / "none.swc")]) == 2
    assert "none.swc: no such file" in capsys.readouterr().err
    assert main(["serve", "--surface", "t.vtp"]) == 2
    assert "--surface and --path need a FILE" in capsys.readouterr().err
    assert main(["serve", "--port", "0"]) == 2
    assert "--port must be in 1..65535, got 0" in capsys.readouterr().err
    # a busy port is said at once, before the scene is built
    import socket

    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        t0 = time.monotonic()
        assert main(["serve", "--port", str(port)]) == 2
        assert time.monotonic() - t0 < 5.0
    out = capsys.readouterr()
    assert f"cannot listen on 127.0.0.1:{port}: [Errno" in out.err
    assert "in use" in out.err and "opening" not in out.out


# -- the server and the browser ------------------------------------------------------------
@pytest.fixture(scope="module")
def server():
    pytest.importorskip("PIL")
    try:
        import trame.app
    except ImportError:
        _need(False, "trame is not installed (pip install 'vesselvtk[app]')")
    assert trame.app.get_server  # the server is trame's
    from vesselvtk.app.launch import serve_subprocess

    try:
        with serve_subprocess(["--size", "256", "--resolution", "64"]) as srv:
            yield {"url": srv.url, "port": srv.port, "proc": srv.proc, "log": srv.log}
    except RuntimeError as e:
        pytest.fail(str(e))


@pytest.fixture(scope="module")
def browser(server):
    _need(CHROMIUM is not None, "no chromium on PATH (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need(False, "playwright is not installed (pip install playwright)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                              args=["--no-sandbox", "--disable-gpu"])
        try:
            yield b
        finally:
            b.close()


def _get(server, path):
    with urllib.request.urlopen(server["url"].rstrip("/") + path, timeout=60) as r:
        return json.loads(r.read())


def _open(browser, url):
    page = browser.new_page(viewport={"width": 1200, "height": 700})
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(url)
    _wait_frames(page, 1, 1)
    return page


def _frames(page):
    return (int(page.get_attribute("#view3d", "data-frames")),
            int(page.get_attribute("#view2d", "data-frames")))


def _wait_frames(page, n3, n2):
    # the views exist once trame's client has connected and mounted the page's template
    page.wait_for_function(
        "document.getElementById('view3d') && document.getElementById('view2d') && "
        f"Number(document.getElementById('view3d').dataset.frames) >= {n3} && "
        f"Number(document.getElementById('view2d').dataset.frames) >= {n2} && "
        "window.vv && window.vv.state !== null")


def _png(page, sel):
    return page.locator(sel).screenshot()


def _known_edge(server):
    rows = _get(server, "/api/edges?limit=5")["edges"]
    assert rows, "the server found no 2D line that picks its own edge"
    return rows[0]


def test_click_2d_edge_selects_in_both_views(server, browser):
    page = _open(browser, server["url"])
    try:
        for sel in ("#view3d", "#view2d", "#selection", "#pattern", "#threshold"):
            assert page.locator(sel).count() == 1, sel
        # a trame page: trame's client is connected and answers the app's triggers
        assert page.evaluate("document.documentElement.dataset.appName") == "trame"
        assert page.evaluate("window.trame.trigger('vv_health')"
                             ".then((h) => h.ok)") is True
        row = _known_edge(server)
        before3d = _png(page, "#view3d")
        f3, f2 = _frames(page)
        page.click("#view2d", position={"x": row["x"], "y": row["y"]})
        page.wait_for_function(
            f"document.getElementById('selection').textContent.startsWith('edge {row['edge']} ')")
        _wait_frames(page, f3 + 1, f2 + 1)
        assert _png(page, "#view3d") != before3d  # the branch lit up in 3D
        assert f"sel={row['edge']}" in page.url
        # the sample is in mm: lengths, radii, distances and the threshold say so
        text = page.text_content("#selection")
        assert " mm  mean radius " in text and "wall to tumour " in text, text
        assert text.count(" mm") == 4, text
        assert page.text_content("#units") == "mm"
        # an empty spot of the 2D view clears the selection
        f3, f2 = _frames(page)
        page.click("#view2d", position={"x": 2, "y": 2})
        page.wait_for_function(
            "document.getElementById('selection').textContent.startsWith('no selection')")
        assert "sel=" not in page.url
    finally:
        page.close()


def test_click_3d_vessel_selects_its_branch(server, browser):
    rows = _get(server, "/api/edges?view=3d&limit=3")["edges"]
    assert rows, "the server found no vessel pixel in the 3D view"
    row = rows[0]
    page = _open(browser, server["url"])
    try:
        f3, f2 = _frames(page)
        before2d = _png(page, "#view2d")
        page.click("#view3d", position={"x": row["x"], "y": row["y"]})
        page.wait_for_function(
            f"document.getElementById('selection').textContent.startsWith('edge {row['edge']} ')")
        _wait_frames(page, f3 + 1, f2 + 1)
        assert _png(page, "#view2d") != before2d  # the branch lit up in 2D
        assert page.evaluate("window.vv.state.selection") == [row["edge"]]
    finally:
        page.close()


def test_drag_3d_brings_new_frames(server, browser):
    page = _open(browser, server["url"])
    try:
        box = page.locator("#view3d").bounding_box()
        before = _png(page, "#view3d")
        f3, _ = _frames(page)
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(cx, cy)
        page.mouse.down()
        for k in range(1, 6):
            page.mouse.move(cx + 12 * k, cy + 3 * k)
        page.mouse.up()
        page.wait_for_function(
            f"Number(document.getElementById('view3d').dataset.frames) > {f3} && "
            "window.vv.sent.size === 0")
        assert _png(page, "#view3d") != before
        assert "cam=" in page.url
        lat = page.evaluate("window.vv.latencies")
        assert len(lat) == 5 and all(v > 0 for v in lat)
    finally:
        page.close()


def test_threshold_updates_both_views(server, browser):
    page = _open(browser, server["url"])
    try:
        b3, b2 = _png(page, "#view3d"), _png(page, "#view2d")
        f3, f2 = _frames(page)
        page.eval_on_selector("#threshold", "e => { e.value = 40; "
                              "e.dispatchEvent(new Event('change')); }")
        _wait_frames(page, f3 + 1, f2 + 1)
        page.wait_for_function("window.vv.state.threshold === 40")
        assert "thr=40" in page.url
        assert _png(page, "#view3d") != b3 and _png(page, "#view2d") != b2
    finally:
        page.close()


def test_bad_upload_message_and_server_keeps_running(server, browser, tmp_path):
    page = _open(browser, server["url"])
    try:
        page.set_input_files("#upload", files=[{"name": "bad.swc", "mimeType": "text/plain",
                                                "buffer": b"1 1 0 0 zero 1 -1\nnot a tree\n"}])
        page.wait_for_selector("#message", state="visible")
        text = page.text_content("#message")
        # the file's own name, once; not the server's temporary folder
        assert text.startswith("bad.swc:") and text.count("bad.swc") == 1, text
        assert "vesselvtk-uploads" not in text and "/tmp" not in text, text
        assert _get(server, "/api/health")["ok"] is True
        assert server["proc"].poll() is None
        page.set_input_files("#upload", files=[{"name": "notes.txt", "mimeType": "text/plain",
                                                "buffer": b"hello"}])
        page.wait_for_function("document.getElementById('message').textContent"
                               ".includes('notes.txt: not a tree file')")
        f3, f2 = _frames(page)  # the tab still works
        page.click("#reset")
        _wait_frames(page, f3 + 1, f2 + 1)
    finally:
        page.close()


def _dark_centre(page, view="3d"):
    """Fraction of non-background pixels of the frame a view shows (its JPEG, without the
    element's border) and their centroid (x, y in 0..1)."""
    import base64
    import io

    import numpy as np
    from PIL import Image

    src = page.get_attribute(f"#view{view}", "src")
    jpeg = base64.b64decode(src.split(",", 1)[1])
    img = np.asarray(Image.open(io.BytesIO(jpeg)).convert("L"), float)
    ys, xs = np.nonzero(img < 200)
    h, w = img.shape
    if not len(xs):
        return 0.0, (None, None)
    return len(xs) / img.size, (xs.mean() / w, ys.mean() / h)


def test_good_upload_with_progress(server, browser, tmp_path):
    import vesselvtk as vv

    tree = vv.samples.liver_tree(n_edges=60, seed=3)
    f = tmp_path / "small.swc"
    vv.write_tree(tree, f)
    # 400 mm away from the sample's coordinates (that upload was blank: VTK culled the
    # traced frame of a tree away from the origin)
    rows = [ln.split() for ln in f.read_text().splitlines()]
    f.write_text("\n".join(" ".join([*r[:2], repr(float(r[2]) + 400.0), *r[3:]])
                           if r and not r[0].startswith("#") else " ".join(r)
                           for r in rows) + "\n")
    page = _open(browser, server["url"])
    try:
        page.set_input_files("#upload", str(f))
        page.wait_for_function("window.vv.state && window.vv.state.file === 'small.swc'")
        page.wait_for_function("document.getElementById('view3d').dataset.seq == "
                               "String(window.vv.lastStateSeq)")
        drawn, (cx, cy) = _dark_centre(page)
        assert drawn > 0.005, drawn  # the tree, not a white view
        assert 0.35 < cx < 0.65 and 0.3 < cy < 0.7, (cx, cy)  # in the middle
        # an SWC file says no units: the page does not invent mm
        assert page.text_content("#units") == "(file units)"
        seen = page.evaluate("window.vv.progressSeen")
        assert any("SDF" in t for t in seen), seen
        # the stages came while the server built the case (trame state pushes)
        live = page.evaluate("window.vv.progressLive")
        assert any("SDF" in t for t in live), live
        assert page.locator("#progress-box").is_hidden()
        assert "file=small.swc" in page.url
    finally:
        page.close()


def test_url_restores_state_and_tabs_are_independent(server, browser):
    row = _known_edge(server)
    a = _open(browser, server["url"])
    b = _open(browser, server["url"])
    try:
        a.click("#view2d", position={"x": row["x"], "y": row["y"]})
        a.wait_for_function(
            f"document.getElementById('selection').textContent.startsWith('edge {row['edge']} ')")
        box = a.locator("#view3d").bounding_box()
        a.mouse.move(box["x"] + 100, box["y"] + 100)
        a.mouse.down()
        a.mouse.move(box["x"] + 160, box["y"] + 110)
        a.mouse.up()
        a.wait_for_function("window.vv.sent.size === 0 && window.vv.state.camera !== null")
        a.select_option("#pattern", "hatch")
        a.wait_for_function("window.vv.state.pattern === 'hatch'")
        a.select_option("#mode", "linear")
        a.wait_for_function("window.vv.state.mode === 'linear'")
        url, state_a = a.url, a.evaluate("window.vv.state")
        # a new tab (its own browser context) at the plain URL starts from the defaults
        d = _open(browser, server["url"])
        try:
            state_d = d.evaluate("window.vv.state")
            assert state_d["mode"] == "radial" and state_d["pattern"] == "stipple"
            assert d.input_value("#mode") == "radial"
        finally:
            d.close()
        # the other tab kept its own selection, camera and pattern
        b.click("#reset")
        b.wait_for_function("window.vv.seq > 1 && window.vv.state !== null")
        time.sleep(0.5)
        state_b = b.evaluate("window.vv.state")
        assert state_b["selection"] == [] and state_b["camera"] is None
        assert state_b["pattern"] == "stipple"
        # a colleague opens the link
        c = _open(browser, url)
        try:
            c.wait_for_function(
                f"document.getElementById('selection').textContent"
                f".startsWith('edge {row['edge']} ')")
            state_c = c.evaluate("window.vv.state")
            assert state_c["selection"] == [row["edge"]]
            assert state_c["pattern"] == "hatch" and state_c["mode"] == "linear"
            assert state_c["camera"] == pytest.approx(state_a["camera"], rel=1e-5, abs=1e-4)
            assert c.input_value("#pattern") == "hatch"
        finally:
            c.close()
    finally:
        a.close()
        b.close()


def test_api_limits_live_tabs_and_page_messages(server, browser):
    assert _get(server, "/api/edges?limit=0")["edges"] == []
    for bad, why in (("-1", "limit must be 0 or more, got -1"),
                     ("abc", "limit 'abc' is not a whole number")):
        with pytest.raises(urllib.error.HTTPError) as e:
            _get(server, f"/api/edges?limit={bad}")
        assert e.value.code == 400 and json.loads(e.value.read())["error"] == why
    def tabs_settle_at(n):  # a closed tab's websocket closes a moment later
        t0 = time.monotonic()
        while _get(server, "/api/health")["tabs"] != n and time.monotonic() - t0 < 20:
            time.sleep(0.1)
        return _get(server, "/api/health")

    n0 = 0
    assert tabs_settle_at(n0)["tabs"] == n0  # the other tests' tabs are closed
    page = browser.new_page(viewport={"width": 1200, "height": 700})
    page.set_default_timeout(TIMEOUT_MS)
    console = []
    page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
    page.on("requestfailed", lambda r: console.append(f"failed: {r.method} {r.url}"))
    page.on("response", lambda r: r.status >= 400 and console.append(f"{r.status}: {r.url}"))
    try:
        page.goto(server["url"] + "?file=sample&sel=99999")
        _wait_frames(page, 1, 1)
        # an edge id the case does not have is said, not dropped silently
        page.wait_for_function("document.getElementById('message').textContent"
                               ".includes('no edge 99999 in sample')")
        assert page.evaluate("window.vv.state.selection") == []
        assert _get(server, "/api/health")["tabs"] == n0 + 1  # the tabs open now
        # trame's client asks for a session launcher first (POST /paraview/): answered
        assert console == [], console
    finally:
        page.close()
    health = tabs_settle_at(n0)
    assert health["tabs"] == n0 and health["tabs_seen"] >= 1, health
    # no pyvista deprecation warning at the start (extract_surface without algorithm=)
    assert not any("extract_surface" in ln for ln in server["log"]), server["log"]


def test_screenshot_of_page_is_not_blank(server, browser, tmp_path):
    import numpy as np
    from PIL import Image

    page = _open(browser, server["url"])
    try:
        out = tmp_path / "page.png"
        page.screenshot(path=str(out))
        img = np.asarray(Image.open(out).convert("RGB"), float)
        box = page.locator("#view3d").bounding_box()
        x0, y0 = int(box["x"]), int(box["y"])
        view = img[y0:y0 + int(box["height"]), x0:x0 + int(box["width"])]
        assert view.std() > 10.0  # vessels drawn, not an empty image
    finally:
        page.close()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([str(Path(__file__)), "-q"]))
