"""Latency of ``vesselvtk serve``: from a drag event in the page to the new 3D image shown.

Starts ``vesselvtk serve`` (the shipped 1000-edge liver scene by default; a trame app) on
127.0.0.1 and a free port, opens the page in headless chromium (Playwright, Debian's
``chromium``), and sends ``--events`` drag steps one at a time in the 3D view, each waiting
for its frame; the page measures ``performance.now()`` from the pointer event to the new
image's ``onload``. The same run reports the server's own time per frame (apply state + VTK
render incl. the trace, and the JPEG encoding) as the baseline: what the web adds is the
difference; a second line splits it (the trame trigger's round trip as the page sees it,
the server's time inside the trigger, and answer -> image shown). Issue 14's target:
median <= 100 ms at 512^2 with the 1000-edge sample on two cores.

Run::

    python benchmarks/bench_app.py --size 512 --events 50
    python benchmarks/bench_app.py --size 256 --events 20 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys


def percentile(v, q):
    import numpy as np

    return float(np.percentile(np.asarray(v, float), q))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512, help="pixels of each view (512)")
    ap.add_argument("--events", type=int, default=50, help="drag events (50)")
    ap.add_argument("--resolution", type=int, default=128, help="SDF resolution (128)")
    ap.add_argument("--file", help="a tree file instead of the sample")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)
    chromium = os.environ.get("VESSELVTK_CHROMIUM") or shutil.which("chromium")
    if chromium is None:
        sys.exit("no chromium on PATH (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    from vesselvtk.app.launch import serve_subprocess

    with serve_subprocess(["--size", args.size, "--resolution", args.resolution],
                          file=args.file, timeout=300) as served, sync_playwright() as p:
        url, startup = served.url, served.started_s
        b = p.chromium.launch(executable_path=chromium, headless=True,
                              args=["--no-sandbox", "--disable-gpu"])
        page = b.new_page(viewport={"width": 2 * args.size + 400,
                                    "height": args.size + 200})
        page.set_default_timeout(120_000)
        page.goto(url)
        page.wait_for_function("document.getElementById('view3d') && "
                               "Number(document.getElementById('view3d').dataset.frames)"
                               " >= 1 && window.vv && window.vv.state !== null")
        box = page.locator("#view3d").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(cx, cy)
        page.mouse.down()
        server_ms, trace_ms, encode_ms, handle_ms = [], [], [], []
        x = cx
        for k in range(args.events + 1):  # the first one warms up
            n = page.evaluate("window.vv.latencies.length")
            x += 4 if (k // 10) % 2 == 0 else -4
            page.mouse.move(x, cy)
            page.wait_for_function(f"window.vv.latencies.length > {n} && "
                                   "window.vv.sent.size === 0")
            page.wait_for_function("window.vv.state && window.vv.lastStateSeq >= "
                                   "window.vv.seq")
            t = page.evaluate("window.vv.timings")
            if k:
                server_ms.append(t.get("render", 0.0) + t.get("encode", 0.0))
                trace_ms.append(t.get("lv_trace", 0.0))
                encode_ms.append(t.get("encode", 0.0))
                handle_ms.append(t.get("handle", 0.0))
        page.mouse.up()
        lat = page.evaluate("window.vv.latencies")[1:]
        rtt = page.evaluate("window.vv.roundTrips")[-len(lat):]
        shown = page.evaluate("window.vv.displays")[-len(lat):]
        b.close()
    med = percentile(lat, 50)
    srv = percentile(server_ms, 50)
    res = {"size": args.size, "events": len(lat), "cores": os.cpu_count(),
           "startup_s": round(startup, 1),
           "latency_median_ms": round(med, 1), "latency_p90_ms": round(percentile(lat, 90), 1),
           "server_median_ms": round(srv, 1), "trace_median_ms":
           round(percentile(trace_ms, 50), 1), "jpeg_median_ms":
           round(percentile(encode_ms, 50), 1), "web_overhead_ms": round(med - srv, 1),
           "latency_over_server": round(med / max(srv, 1e-9), 2), "target_ms": 100.0,
           "trigger_round_trip_median_ms": round(percentile(rtt, 50), 1),
           "server_handle_median_ms": round(percentile(handle_ms, 50), 1),
           "answer_to_image_median_ms": round(percentile(shown, 50), 1)}
    print(f"vesselvtk serve latency, drag -> new 3D image in chromium, {res['events']} events, "
          f"{args.size}^2 per view, {os.cpu_count()} cores visible")
    print(f"{'median':>10} {'p90':>8} {'server':>8} {'trace':>8} {'jpeg':>6} {'web':>6} "
          f"{'ratio':>6}  target")
    print(f"{med:10.1f} {res['latency_p90_ms']:8.1f} {srv:8.1f} {res['trace_median_ms']:8.1f} "
          f"{res['jpeg_median_ms']:6.1f} {res['web_overhead_ms']:6.1f} "
          f"{res['latency_over_server']:6.2f}  <= 100 ms: {'met' if med <= 100 else 'NOT met'}")
    print(f"  trame trigger round trip {res['trigger_round_trip_median_ms']:.1f} ms (server "
          f"handles it in {res['server_handle_median_ms']:.1f}), answer -> image shown "
          f"{res['answer_to_image_median_ms']:.1f} ms (medians)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return res


if __name__ == "__main__":
    main()
