"""Screenshots of the ``vesselvtk serve`` page in headless chromium (issue 14).

* ``app_page.png``: the page as it opens on the shipped liver scene (3D view with the
  tumours and the access path composited by depth, 2D graph, side panel);
* ``app_selection.png``: after a click on a 2D line (the branch highlighted in both views,
  its numbers in the side panel), a drag in 3D, the hatch pattern and a 30 mm threshold.

The page is the trame app of ``vesselvtk serve`` (trame's vue3 client, the views streamed
as JPEG answers of trame triggers). Run from the repository root (needs ``apt-get install
chromium`` and ``pip install -e ".[app]" playwright``)::

    python docs/gallery/make_app_gallery.py
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent
SIZE = 448


def main():
    from playwright.sync_api import sync_playwright

    chromium = os.environ.get("VESSELVTK_CHROMIUM") or shutil.which("chromium")
    if chromium is None:
        sys.exit("no chromium on PATH (apt-get install chromium)")
    from vesselvtk.app.launch import serve_subprocess

    with serve_subprocess(["--size", SIZE], timeout=300) as served:
        url = served.url
        with urllib.request.urlopen(url + "api/edges?limit=40", timeout=120) as r:
            rows = json.loads(r.read())["edges"]
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=chromium, headless=True,
                                  args=["--no-sandbox", "--disable-gpu"])
            page = b.new_page(viewport={"width": 2 * SIZE + 360, "height": SIZE + 90})
            page.set_default_timeout(120_000)
            page.goto(url)
            # the views exist once trame's client has mounted the page's template
            page.wait_for_function("document.getElementById('view3d') && "
                                   "document.getElementById('view2d') && "
                                   "Number(document.getElementById('view3d').dataset.frames)"
                                   " >= 1 && Number(document.getElementById('view2d')"
                                   ".dataset.frames) >= 1 && window.vv.state !== null")
            page.screenshot(path=str(HERE / "app_page.png"))
            # one of the longest 2D lines: a long branch, visible in both views
            row = rows[min(len(rows) - 1, 1)]
            page.select_option("#pattern", "hatch")
            page.wait_for_function("window.vv.state.pattern === 'hatch'")
            page.eval_on_selector("#threshold", "e => { e.value = 30; "
                                  "e.dispatchEvent(new Event('change')); }")
            page.wait_for_function("window.vv.state.threshold === 30")
            box = page.locator("#view3d").bounding_box()
            page.mouse.move(box["x"] + 200, box["y"] + 200)
            page.mouse.down()
            for k in range(1, 9):
                page.mouse.move(box["x"] + 200 + 6 * k, box["y"] + 200 + 2 * k)
            page.mouse.up()
            page.wait_for_function("window.vv.sent.size === 0")
            page.click("#view2d", position={"x": row["x"], "y": row["y"]})
            page.wait_for_function("document.getElementById('selection').textContent"
                                   f".startsWith('edge {row['edge']} ')")
            page.wait_for_function("window.vv.lastStateSeq >= window.vv.seq")
            time.sleep(0.5)
            page.screenshot(path=str(HERE / "app_selection.png"))
            print("wrote", HERE / "app_page.png", "and", HERE / "app_selection.png",
                  "URL:", page.url)
            b.close()


if __name__ == "__main__":
    main()
