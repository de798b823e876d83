"""The trame app of ``vesselvtk serve``: one trame server, one page, every tab its own view.

The server is trame's (``trame.app.get_server``, client ``vue3``, wslink on aiohttp); the
page is built from trame widgets (:func:`vesselvtk.app.page.build_page`). The tab talks to
the server through trame triggers (``window.trame.trigger(name, args)`` in the page, whose
Promise resolves to the Python function's return value):

* ``vv_frame(tab, query, events, seq)``: the tab's view state as its URL query
  (:meth:`ViewState.to_query <vesselvtk.app.state.ViewState.to_query>`) and the events since
  its last request (``hello``, ``drag`` with dx, dy and zoom summed over the drag steps,
  ``click`` on a view, ``set`` a setting, ``reset``); returns the new state, its URL query,
  the side panel text, the case's options, the server's timings (``handle``: ms inside the
  trigger) and the JPEGs of the views that changed, base64 (``frames: {"3d": str, "2d":
  str}``, shown as data URLs: JPEG bytes would reach the page as a Blob of wslink's message
  turned into one more Blob for the image, two trips through the browser's blob registry a
  frame, 7-20 ms on two busy cores against under 3 ms), and ``error`` where an event was
  refused (then the tab's view before them);
* ``vv_upload(tab, file)``: a tree file from the page's file input (trame sends it as
  ``{name, size, type, content}``); the build stages go to the shared state key
  ``vv_progress`` (``{tab, value, text}``: each tab shows only its own), the answer is
  ``{ok, file, stages}`` or ``{ok: False, error}`` naming the file; the server keeps running;
* ``vv_edges(query, limit, view)`` and ``vv_health()``: what ``GET /api/edges`` and
  ``GET /api/health`` answer too (plain HTTP routes added to trame's aiohttp app through
  ``on_server_bind``, for tests and users' automation without a browser).

The server keeps nothing per tab: a tab's camera, selection, pattern... travel with each
request (and live in its URL and its trame client-only state), so tabs never see each
other's view. Tabs on the same file share one :class:`~vesselvtk.app.cases.Case`. All VTK /
OpenCL work runs on one render thread; a tab sends its next request when the last one is
answered, with the drag steps of the meantime merged, so a drag never queues frames for
cameras already left behind.

Examples
--------
>>> from vesselvtk.app.server import VesselApp
>>> app = VesselApp(size=256)                               # doctest: +SKIP
>>> app.run("127.0.0.1", 8080)                              # doctest: +SKIP
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import os
import re
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

from .cases import TREE_SUFFIXES, CaseError, load_case
from .state import PATTERN_NAMES, StateError, ViewState

__all__ = ["VesselApp", "MAX_UPLOAD", "apply_setting"]

#: Largest accepted upload (bytes).
MAX_UPLOAD = 256 * 1024 * 1024
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
_names = itertools.count(1)


def apply_setting(state: ViewState, key: str, value) -> ViewState:
    """``state`` with one page setting changed (``pattern``, ``color_by``, ``mode``,
    ``threshold``, ``tumours``, ``path``); raises :class:`StateError` on a bad one.

    Examples
    --------
    >>> apply_setting(ViewState(), "pattern", "hatch").pattern
    'hatch'
    >>> apply_setting(ViewState(), "mode", "spiral")
    Traceback (most recent call last):
    ...
    vesselvtk.app.state.StateError: mode 'spiral' is not radial or linear
    """
    if key == "pattern":
        if value not in PATTERN_NAMES:
            raise StateError(f"pattern {value!r} is not one of {', '.join(PATTERN_NAMES)}")
        return replace(state, pattern=value)
    if key == "color_by":
        return replace(state, color_by=str(value))
    if key == "mode":
        if value not in ("radial", "linear"):
            raise StateError(f"mode {value!r} is not radial or linear")
        return replace(state, mode=value)
    if key == "threshold":
        try:
            return replace(state, threshold=float(value))
        except (TypeError, ValueError):
            raise StateError(f"threshold {value!r} is not a number") from None
    if key == "tumours":
        return replace(state, tumours=bool(value))
    if key == "path":
        return replace(state, path=bool(value))
    raise StateError(f"unknown setting {key!r}")


def _websocket_url(page_url):
    """The websocket URL trame's client falls back to for a page at ``page_url`` (``ws://``
    or ``wss://``, the page's host, its folder + ``/ws``), or None where ``page_url`` is
    not an http(s) URL.

    Examples
    --------
    >>> _websocket_url("https://example.org/app/index.html?file=sample")
    'wss://example.org/app/ws'
    >>> _websocket_url("http://127.0.0.1:8080/?sel=3"), _websocket_url("")
    ('ws://127.0.0.1:8080/ws', None)
    """
    from urllib.parse import urlsplit

    u = urlsplit(str(page_url))
    if u.scheme not in ("http", "https") or not u.netloc:
        return None
    path = u.path
    if path.endswith((".html", ".htm")):
        path = path.rsplit("/", 1)[0]
    path = path.rstrip("/")
    if path != path.lower():  # the client lower-cases a launcher's answer
        return None
    return f"{'wss' if u.scheme == 'https' else 'ws'}://{u.netloc}{path}/ws"


class VesselApp:
    """The ``vesselvtk serve`` application: a trame server and the cases it shows.

    Parameters
    ----------
    file : path, optional
        A tree file to open first (key: its file name); default the shipped liver scene.
    surfaces : sequence of paths
        Tumour surfaces of ``file``.
    path : path, optional
        Access path of ``file``.
    size : int, default: 512
        Pixel size of each view.
    resolution : int, default: 128
        SDF voxels along the longest axis.
    upload_dir : path, optional
        Where uploads are kept (default a temporary folder).
    max_cases : int, default: 3
        Cases kept open (least recently used closed first; the first file stays).

    Attributes
    ----------
    server : trame_server.Server
        The trame server (its ``state``, ``controller`` and ``ui``).

    Examples
    --------
    >>> VesselApp(size=256).default_key                     # doctest: +SKIP
    'sample'
    """

    def __init__(self, file=None, *, surfaces=(), path=None, size=512, resolution=128,
                 upload_dir=None, max_cases=3):
        self.size = int(size)
        self.resolution = int(resolution)
        self.max_cases = max(int(max_cases), 1)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vesselvtk-render")
        self._tmp = None
        if upload_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="vesselvtk-uploads-")
            upload_dir = self._tmp.name
        self.upload_dir = Path(upload_dir)
        self.upload_dir.mkdir(parents=True, exist_ok=True)
        self.files: dict = {}  # key -> (source, surfaces, path)
        if file is None:
            self.default_key = "sample"
            self.files["sample"] = ("sample", (), None)
        else:
            p = Path(file)
            if p.suffix.lower() not in TREE_SUFFIXES:
                raise CaseError(f"{p.name}: not a tree file ({' '.join(TREE_SUFFIXES)})")
            if not p.is_file():
                raise CaseError(f"{file}: no such file")
            self.default_key = p.name
            self.files[p.name] = (str(p), tuple(surfaces or ()), path)
            self.files.setdefault("sample", ("sample", (), None))
        self.cases: dict = {}
        self.frames = 0
        self.tabs_seen: set = set()
        self._ws = None  # the wslink web server (on_server_bind), for the live connections
        self._loop = None
        self.server = self._build_server()

    # -- the trame server ----------------------------------------------------------------
    def _build_server(self):
        from trame.app import get_server

        from .page import build_page

        server = get_server(f"vesselvtk-serve-{next(_names)}", client_type="vue3",
                            ws_max_msg_size=MAX_UPLOAD + (1 << 20))
        build_page(server, self.size)
        ctrl = server.controller
        server.trigger("vv_frame")(self._on_frame)
        server.trigger("vv_upload")(self._on_upload)
        server.trigger("vv_edges")(self._on_edges)
        server.trigger("vv_health")(self.health)
        ctrl.on_server_bind.add(self._bind_routes)
        return server

    def _bind_routes(self, wslink_server):
        """Plain HTTP routes beside trame's page and websocket: ``/api/edges`` and
        ``/api/health`` (JSON, for automation without a browser)."""
        from aiohttp import web

        self._ws = wslink_server

        async def edges(request):
            q = request.query
            try:
                rows = await self._on_edges(q.get("file", ""), q.get("limit", "20"),
                                            q.get("view", "2d"), q.get("mode", "radial"))
            except (CaseError, ValueError) as err:
                return web.json_response({"error": str(err)}, status=400)
            return web.json_response(rows)

        async def health(request):
            return web.json_response(self.health())

        async def launcher(request):
            # trame's client first asks a session launcher (wslink's protocol: POST
            # <page>/paraview/, answered with the websocket to use) and, refused (405 from
            # the static files: a red line in the browser's console), falls back to
            # <page>/ws. The answer here is that fallback, said at once.
            ws = _websocket_url(request.headers.get("Referer", ""))
            if ws is None:  # the page's URL unknown: the client's own fallback
                return web.Response(status=404, text="no session launcher here")
            return web.json_response({"sessionURL": ws})

        router = wslink_server.app.router
        router.add_get("/api/edges", edges)
        router.add_get("/api/health", health)
        router.add_post("/paraview/", launcher)
        router.add_post("/paraview", launcher)

    async def _run(self, fn, *args):
        return await asyncio.get_running_loop().run_in_executor(self._pool, fn, *args)

    # -- cases (render thread) -------------------------------------------------------------
    def _case(self, key, progress=None):
        case = self.cases.pop(key, None)
        if case is None:
            if key not in self.files:
                raise CaseError(f"no file {key!r} on this server (files: "
                                f"{', '.join(sorted(self.files))})")
            src, surfaces, path = self.files[key]
            case = load_case(src, key=key, size=self.size, resolution=self.resolution,
                             surfaces=surfaces, path=path, progress=progress)
        self.cases[key] = case  # most recently used last
        while len(self.cases) > self.max_cases:
            old = next(k for k in self.cases if k != key)
            self.cases.pop(old).close()
        return case

    def _fresh(self, key):
        """The default state of a case (without opening it: its defaults are applied by
        :meth:`Case.check` on the first frame)."""
        case = self.cases.get(key)
        if case is not None:
            return case.default_state()
        if key == "sample":
            return ViewState(file="sample", color_by="surface", threshold=15.0)
        return ViewState(file=key, color_by="", threshold=None)  # "": the case's own

    def _panel(self, case, state):
        if not state.selection:
            return "no selection: click a vessel in either view"
        return "\n\n".join(case.info(e) for e in state.selection)

    def _events(self, query, events):
        """A tab's state from its URL query and its events: (state, drag, click, views)."""
        state, drag, click, need = None, [0.0, 0.0, 1.0], None, set()
        for ev in events:
            kind = ev.get("type")
            if kind == "hello" or state is None:
                q = str(query or "")
                st = ViewState.from_query(q, self._fresh(self.default_key))
                if "file=" in q and st.file in self.files:
                    st = ViewState.from_query(q, self._fresh(st.file))
                state = st
                if kind == "hello":
                    need |= {"3d", "2d"}
                    continue
            if kind == "drag":
                drag[0] += float(ev.get("dx", 0.0))
                drag[1] += float(ev.get("dy", 0.0))
                drag[2] *= min(max(float(ev.get("zoom", 1.0)), 0.2), 5.0)
                need.add("3d")
            elif kind == "click":
                view = "2d" if ev.get("view") == "2d" else "3d"
                click = (view, float(ev["x"]), float(ev["y"]))
            elif kind == "reset":
                state = replace(state, camera=None)
                drag = [0.0, 0.0, 1.0]
                need |= {"3d", "2d"}
            elif kind == "set":
                key, value = ev.get("key"), ev.get("value")
                if key == "file":
                    if value not in self.files:
                        raise StateError(f"no file {value!r} on this server")
                    state = self._fresh(str(value))
                else:
                    state = apply_setting(state, key, value)
                need |= {"3d", "2d"}
            else:
                raise StateError(f"unknown event {kind!r}")
        return state, drag, click, need

    def _work(self, state, drag, click, need):
        """One round on the render thread: the camera, a click (pick + select), then the
        frames. Returns the answer of ``vv_frame``."""
        case = self._case(state.file)
        notes: list = []
        state = case.check(state, notes)
        if drag != [0.0, 0.0, 1.0]:
            state = replace(state, camera=case.rotate(case.camera_of(state), *drag))
        if click is not None:
            view, x, y = click
            e = case.pick(state, view, x, y)
            state = replace(state, selection=() if e is None else (int(e),))
            need = {"3d", "2d"}
        views = tuple(v for v in ("3d", "2d") if v in need)
        jpegs = dict(zip(views, case.frame(state, views=views))) if views else {}
        self.frames += 1
        options = {"color_by": case.color_names(), "patterns": list(PATTERN_NAMES),
                   "threshold_range": list(case.threshold_range), "risk": case.risk,
                   "files": sorted(self.files), "edges": case.n_edges,
                   "tumours": bool(case.lv.tumours), "path": case.lv.path is not None,
                   "units": case.units}
        return {"state": asdict(state), "query": state.to_query(),
                "panel": self._panel(case, state), "options": options,
                "timings": dict(case.timings), "notes": notes,
                "frames": {v: base64.b64encode(b).decode("ascii") for v, b in jpegs.items()}}

    # -- triggers --------------------------------------------------------------------------
    async def _on_frame(self, tab, query, events, seq=0):
        """``vv_frame``: see the module docstring."""
        t0 = time.perf_counter()
        self.tabs_seen.add(str(tab))
        error = None
        try:
            state, drag, click, need = self._events(query, list(events or ()))
            if state is None:  # nothing to do
                return {"seq": seq}
            ans = await self._run(self._work, state, drag, click, need)
        except (CaseError, StateError, ValueError, KeyError, TypeError) as err:
            error = str(err)
            ans = None
        except Exception as err:  # the server keeps running; the tab hears why
            error = f"render failed: {err}"
            ans = None
        if ans is None:  # the tab's view before these events, else the first file's
            try:
                state = self._events(query, [{"type": "hello"}])[0]
                ans = await self._run(self._work, state, [0.0, 0.0, 1.0], None, {"3d", "2d"})
            except Exception:
                try:
                    ans = await self._run(self._work, self._fresh(self.default_key),
                                          [0.0, 0.0, 1.0], None, {"3d", "2d"})
                except Exception as err:  # pragma: no cover - the first file renders
                    return {"seq": seq, "error": f"{error}; and render failed: {err}"}
        ans["seq"] = seq
        ans["timings"]["handle"] = 1e3 * (time.perf_counter() - t0)
        # what the case could not show (an edge id it does not have...): said, not dropped
        error = "\n".join([error] * bool(error) + ans.pop("notes", []))
        if error:
            ans["error"] = error
        return ans

    def _progress(self, tab, stages):
        loop = self._loop or asyncio.get_event_loop()
        state = self.server.state

        def push(value, text):
            with state:
                state.vv_progress = {"tab": tab, "value": value, "text": text,
                                     "n": len(stages)}

        def report(fraction, text):
            stages.append(text)
            loop.call_soon_threadsafe(push, float(fraction), str(text))

        return report

    async def _on_upload(self, tab, file):
        """``vv_upload``: see the module docstring."""
        self._loop = asyncio.get_running_loop()
        if not isinstance(file, dict) or "name" not in file:
            return {"ok": False, "error": "upload: expected a file"}
        raw = Path(str(file.get("name") or "upload")).name or "upload"
        if file.get("error"):
            return {"ok": False, "error": f"{raw}: could not be read ({file['error']})"}
        name = _SAFE.sub("_", Path(raw).name).strip("._") or "upload"
        if Path(name).suffix.lower() not in TREE_SUFFIXES:
            return {"ok": False, "error": f"{raw}: not a tree file ({' '.join(TREE_SUFFIXES)})"}
        content = file.get("content") or b""
        if not isinstance(content, (bytes, bytearray, memoryview)):
            return {"ok": False, "error": f"{raw}: no file content received"}
        if len(content) > MAX_UPLOAD:
            return {"ok": False, "error": f"{raw}: larger than {MAX_UPLOAD >> 20} MiB"}
        key, n = name, 1
        while key in self.files:
            n += 1
            key = f"{Path(name).stem}-{n}{Path(name).suffix}"
        dest = self.upload_dir / key
        dest.write_bytes(bytes(content))
        self.files[key] = (str(dest), (), None)
        stages = [f"uploaded {raw}"]
        report = self._progress(str(tab), stages)
        report(0.04, stages[0])
        try:
            await self._run(self._case, key, report)
        except Exception as err:  # a bad file: the tab hears why, the server goes on
            self.files.pop(key, None)
            dest.unlink(missing_ok=True)
            # the file's own name, once (load_case names it by key, without the server's
            # folder: cases._own_name)
            msg = str(err)
            if key != raw:
                msg = re.sub(rf"(?<![\w.-]){re.escape(key)}(?![\w-])", raw, msg)
            if not msg.startswith(raw):
                msg = f"{raw}: {msg}"
            return {"ok": False, "error": msg, "stages": stages}
        return {"ok": True, "file": key, "stages": stages}

    async def _on_edges(self, file="", limit=20, view="2d", mode="radial"):
        """``vv_edges`` / ``GET /api/edges?file=KEY&mode=radial&limit=N&view=2d``: image
        positions where a click picks an edge, in the default view of the case (2D: graph
        line midpoints; ``view=3d``: vessel pixels of the home camera)."""
        key = file or self.default_key
        view = "3d" if view == "3d" else "2d"
        if mode not in ("radial", "linear"):
            raise ValueError(f"mode {mode!r} is not radial or linear")
        try:
            limit = int(limit)
        except (TypeError, ValueError):
            raise ValueError(f"limit {limit!r} is not a whole number") from None
        if limit < 0:
            raise ValueError(f"limit must be 0 or more, got {limit}")

        def work():
            case = self._case(key)
            state = case.check(replace(case.default_state(), mode=mode))
            return case.edge_positions(state, limit=limit, view=view)

        rows = await self._run(work)
        return {"file": key, "mode": mode, "view": view, "size": self.size,
                "edges": [{"edge": e, "x": x, "y": y} for e, x, y in rows]}

    def health(self):
        """``vv_health`` / ``GET /api/health``: ``{"ok": True, "tabs": ..., "tabs_seen":
        ..., "frames": ..., "files": [...]}`` (``tabs``: the tabs open now, trame's
        websocket connections; ``tabs_seen``: the tabs that have asked for a frame since the
        start; ``frames``: the rounds rendered).

        Examples
        --------
        >>> app = VesselApp(size=128)
        >>> app.health()["files"]
        ['sample']
        >>> app.close()
        """
        live = sum(len(getattr(h, "connections", ()))
                   for h in getattr(self._ws, "_ws_handlers", ()))
        return {"ok": True, "tabs": live, "tabs_seen": len(self.tabs_seen),
                "frames": self.frames, "files": sorted(self.files)}

    # -- life ------------------------------------------------------------------------------
    def warm(self):
        """Open the first case now (before the first tab connects).

        Examples
        --------
        >>> app = VesselApp(size=256); app.warm(); sorted(app.cases)   # doctest: +SKIP
        ['sample']
        """
        self._pool.submit(self._case, self.default_key).result()

    def close(self):
        """Close every case and the render thread."""
        def shut():
            for c in self.cases.values():
                c.close()
            self.cases.clear()
        self._pool.submit(shut).result()
        self._pool.shutdown()
        if self._tmp is not None:
            self._tmp.cleanup()

    def run(self, host="127.0.0.1", port=8080, *, ready=None):
        """Serve (trame's ``server.start``) until interrupted. ``ready(url)`` is called
        once the port listens.

        Examples
        --------
        >>> VesselApp().run("127.0.0.1", 8080, ready=print)   # doctest: +SKIP
        http://127.0.0.1:8080/
        """
        # trame would read its own options from sys.argv (ours): give it only these
        os.environ["TRAME_ARGS"] = f"--server --host {host} --port {int(port)} --timeout 0"
        # JPEGs do not deflate: no per-message compression of the frames
        os.environ.setdefault("WSLINK_WS_COMPRESS", "0")
        server = self.server

        def on_ready(**_):
            self._loop = asyncio.get_event_loop()
            if ready is not None:
                ready(f"http://{host}:{server.port}/")

        server.controller.on_server_ready.add(on_ready)
        try:
            server.start(host=host, port=int(port), open_browser=False, timeout=0,
                         show_connection_info=False, disable_logging=True)
        finally:
            self.close()


