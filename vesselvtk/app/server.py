"""The web server of ``vesselvtk serve``: one page, one WebSocket per browser tab.

Routes:

* ``GET /``: the page (:data:`vesselvtk.app.page.PAGE`);
* ``GET /ws``: the tab's WebSocket. The tab sends JSON events (``hello`` with its URL
  query, ``drag``, ``zoom``, ``click``, ``set``, ``reset``); the server answers with JSON
  (``state``: the tab's state, its URL query and the side panel text; ``progress``;
  ``error``) and binary frames (1 byte view: 0 = 3D, 1 = 2D; 4 bytes little-endian
  sequence number of the last event the frame includes; the JPEG);
* ``POST /upload?tab=ID``: a tree file (multipart field ``file``); the tab sees the
  build stages as ``progress`` messages and switches to the new case, or gets an
  ``error`` naming the file (the server keeps running);
* ``GET /api/edges?file=KEY&mode=radial&limit=N&view=2d``: image positions where a click
  picks an edge, in the default view of the case (2D: graph line midpoints; ``view=3d``:
  vessel pixels of the home camera), for tests and users' automation; ``GET /api/health``.

Every tab has its own :class:`~vesselvtk.app.state.ViewState` (camera, selection,
pattern...); tabs on the same file share one :class:`~vesselvtk.app.cases.Case`. All
VTK / OpenCL work runs on one render thread; events that arrive while a frame is being
made are merged, so a drag never queues frames for cameras already left behind.

Examples
--------
>>> from vesselvtk.app.server import VesselApp
>>> app = VesselApp(size=256)                               # doctest: +SKIP
>>> app.run("127.0.0.1", 8080)                              # doctest: +SKIP
"""

from __future__ import annotations

import asyncio
import json
import re
import struct
import tempfile
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

from .cases import TREE_SUFFIXES, CaseError, load_case
from .page import PAGE
from .state import PATTERN_NAMES, StateError, ViewState

__all__ = ["VesselApp", "MAX_UPLOAD"]

#: Largest accepted upload (bytes).
MAX_UPLOAD = 256 * 1024 * 1024
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


class _Tab:
    def __init__(self, ws, state):
        self.id = uuid.uuid4().hex[:12]
        self.ws = ws
        self.state = state
        self.seq = 0
        self.drag = [0.0, 0.0, 1.0]  # pending dx, dy, zoom
        self.need = {"3d", "2d"}
        self.click = None
        self.wake = asyncio.Event()
        self.busy = False


class VesselApp:
    """The ``vesselvtk serve`` application.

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
        self.tabs: dict = {}
        self.frames = 0

    # -- cases (render thread) ---------------------------------------------------------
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

    def _panel(self, case, state):
        if not state.selection:
            return "no selection: click a vessel in either view"
        return "\n\n".join(case.info(e) for e in state.selection)

    def _work(self, tab_state, drag, click, need):
        """One round on the render thread: a click (pick + select), then the camera, then
        the frames. Returns (state, {view: jpeg}, panel, options, timings)."""
        case = self._case(tab_state.file)
        state = case.check(tab_state)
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
                   "tumours": bool(case.lv.tumours), "path": case.lv.path is not None}
        return state, jpegs, self._panel(case, state), options, dict(case.timings)

    # -- tabs ----------------------------------------------------------------------------
    async def _send(self, tab, msg):
        if not tab.ws.closed:
            await tab.ws.send_str(json.dumps(msg))

    async def _tab_loop(self, tab):
        loop = asyncio.get_running_loop()
        while not tab.ws.closed:
            await tab.wake.wait()
            tab.wake.clear()
            drag, tab.drag = tab.drag, [0.0, 0.0, 1.0]
            click, tab.click = tab.click, None
            need, tab.need = tab.need, set()
            seq = tab.seq
            try:
                state, jpegs, panel, options, timings = await loop.run_in_executor(
                    self._pool, self._work, tab.state, drag, click, need)
            except (CaseError, StateError) as err:
                await self._send(tab, {"type": "error", "message": str(err)})
                if tab.state.file != self.default_key:
                    tab.state = replace(tab.state, file=self.default_key, camera=None,
                                        selection=())
                    tab.need = {"3d", "2d"}
                    tab.wake.set()
                continue
            except Exception as err:  # the server keeps running; the tab hears why
                await self._send(tab, {"type": "error", "message": f"render failed: {err}"})
                continue
            tab.state = state
            if tab.ws.closed:
                break
            for view, data in jpegs.items():
                head = struct.pack("<BI", 0 if view == "3d" else 1, seq)
                await tab.ws.send_bytes(head + data)
            await self._send(tab, {"type": "state", "state": _state_json(state),
                                   "query": state.to_query(), "panel": panel,
                                   "options": options, "timings": timings, "seq": seq})

    def _on_event(self, tab, msg):
        kind = msg.get("type")
        s = tab.state
        if "seq" in msg:
            tab.seq = int(msg["seq"])
        if kind == "drag":
            tab.drag[0] += float(msg.get("dx", 0.0))
            tab.drag[1] += float(msg.get("dy", 0.0))
            tab.need.add("3d")
        elif kind == "zoom":
            tab.drag[2] *= min(max(float(msg.get("factor", 1.0)), 0.2), 5.0)
            tab.need.add("3d")
        elif kind == "click":
            view = "2d" if msg.get("view") == "2d" else "3d"
            tab.click = (view, float(msg["x"]), float(msg["y"]))
        elif kind == "reset":
            tab.state = replace(s, camera=None)
            tab.drag = [0.0, 0.0, 1.0]
            tab.need |= {"3d", "2d"}
        elif kind == "set":
            key, value = msg.get("key"), msg.get("value")
            if key == "pattern":
                if value not in PATTERN_NAMES:
                    raise StateError(f"pattern {value!r} is not one of "
                                     f"{', '.join(PATTERN_NAMES)}")
                tab.state = replace(s, pattern=value)
            elif key == "color_by":
                tab.state = replace(s, color_by=str(value))
            elif key == "mode":
                if value not in ("radial", "linear"):
                    raise StateError(f"mode {value!r} is not radial or linear")
                tab.state = replace(s, mode=value)
            elif key == "threshold":
                tab.state = replace(s, threshold=float(value))
            elif key in ("tumours", "path"):
                tab.state = replace(s, **{key: bool(value)})
            elif key == "file":
                if value not in self.files:
                    raise StateError(f"no file {value!r} on this server")
                tab.state = ViewState(file=str(value))
                tab.state = self._fresh(tab.state.file)
            else:
                raise StateError(f"unknown setting {key!r}")
            tab.need |= {"3d", "2d"}
        elif kind == "hello":
            query = str(msg.get("query", ""))
            try:
                st = ViewState.from_query(query, self._fresh(self.default_key))
                if "file=" in query and st.file in self.files:
                    st = ViewState.from_query(query, self._fresh(st.file))
            except StateError:
                tab.state = self._fresh(self.default_key)
                raise
            tab.state = st
            tab.need |= {"3d", "2d"}
        else:
            raise StateError(f"unknown event {kind!r}")
        tab.wake.set()

    def _fresh(self, key):
        """The default state of a case (without opening it: its defaults are applied by
        :meth:`Case.check` on the first frame)."""
        case = self.cases.get(key)
        if case is not None:
            return case.default_state()
        if key == "sample":
            return ViewState(file="sample", color_by="surface", threshold=15.0)
        return ViewState(file=key, color_by="", threshold=None)  # "": the case's own

    async def _ws(self, request):
        from aiohttp import WSMsgType, web

        ws = web.WebSocketResponse(max_msg_size=1 << 20, heartbeat=30.0)
        await ws.prepare(request)
        tab = _Tab(ws, self._fresh(self.default_key))
        self.tabs[tab.id] = tab
        await ws.send_str(json.dumps({"type": "tab", "id": tab.id}))
        task = asyncio.create_task(self._tab_loop(tab))
        try:
            async for m in ws:
                if m.type != WSMsgType.TEXT:
                    continue
                try:
                    self._on_event(tab, json.loads(m.data))
                except (StateError, ValueError, KeyError, TypeError) as err:
                    await self._send(tab, {"type": "error", "message": str(err)})
                    tab.need |= {"3d", "2d"}
                    tab.wake.set()
        finally:
            self.tabs.pop(tab.id, None)
            tab.wake.set()
            task.cancel()
        return ws

    # -- upload --------------------------------------------------------------------------
    async def _upload(self, request):
        from aiohttp import web

        tab = self.tabs.get(request.query.get("tab", ""))
        loop = asyncio.get_running_loop()

        async def fail(message, status=400):
            if tab is not None:
                await self._send(tab, {"type": "error", "message": message})
                await self._send(tab, {"type": "progress", "value": None, "text": ""})
            return web.json_response({"ok": False, "error": message}, status=status)

        try:
            reader = await request.multipart()
            part = await reader.next()
        except Exception:
            return await fail("upload: expected a multipart form with a field 'file'")
        if part is None or getattr(part, "name", None) != "file" or not part.filename:
            return await fail("upload: expected a multipart form with a field 'file'")
        name = _SAFE.sub("_", Path(part.filename).name).strip("._") or "upload"
        if Path(name).suffix.lower() not in TREE_SUFFIXES:
            return await fail(f"{part.filename}: not a tree file "
                              f"({' '.join(TREE_SUFFIXES)})")
        key = name
        n = 1
        while key in self.files:
            n += 1
            key = f"{Path(name).stem}-{n}{Path(name).suffix}"
        dest = self.upload_dir / key
        size = 0
        with open(dest, "wb") as fh:
            while True:
                chunk = await part.read_chunk(1 << 16)
                if not chunk:
                    break
                size += len(chunk)
                if size > MAX_UPLOAD:
                    fh.close()
                    dest.unlink(missing_ok=True)
                    return await fail(f"{part.filename}: larger than {MAX_UPLOAD >> 20} MiB",
                                      413)
                fh.write(chunk)

        def progress(fraction, text):
            if tab is not None:
                asyncio.run_coroutine_threadsafe(
                    self._send(tab, {"type": "progress", "value": fraction, "text": text}),
                    loop)

        self.files[key] = (str(dest), (), None)

        def build():
            self._case(key, progress=progress)

        try:
            await loop.run_in_executor(self._pool, build)
        except Exception as err:  # a bad file: the tab hears why, the server goes on
            self.files.pop(key, None)
            dest.unlink(missing_ok=True)
            msg = str(err) if isinstance(err, CaseError) else f"{part.filename}: {err}"
            return await fail(msg)
        if tab is not None:
            await self._send(tab, {"type": "progress", "value": None, "text": ""})
            tab.state = self.cases[key].default_state()
            tab.need |= {"3d", "2d"}
            tab.wake.set()
        return web.json_response({"ok": True, "file": key})

    # -- automation ----------------------------------------------------------------------
    async def _edges(self, request):
        from aiohttp import web

        q = request.query
        key = q.get("file", self.default_key)
        mode = q.get("mode", "radial")
        limit = int(q.get("limit", "20"))
        view = "3d" if q.get("view") == "3d" else "2d"

        def work():
            case = self._case(key)
            state = case.check(replace(case.default_state(), mode=mode))
            return case.edge_positions(state, limit=limit, view=view)

        try:
            rows = await asyncio.get_running_loop().run_in_executor(self._pool, work)
        except (CaseError, ValueError) as err:
            return web.json_response({"error": str(err)}, status=400)
        return web.json_response({"file": key, "mode": mode, "view": view, "size": self.size,
                                  "edges": [{"edge": e, "x": x, "y": y} for e, x, y in rows]})

    async def _health(self, request):
        from aiohttp import web

        return web.json_response({"ok": True, "tabs": len(self.tabs), "frames": self.frames,
                                  "files": sorted(self.files)})

    async def _page(self, request):
        from aiohttp import web

        return web.Response(text=PAGE.replace("__SIZE__", str(self.size)),
                            content_type="text/html")

    def web_app(self):
        """The ``aiohttp.web.Application``."""
        from aiohttp import web

        app = web.Application(client_max_size=MAX_UPLOAD + (1 << 20))
        app.router.add_get("/", self._page)
        app.router.add_get("/ws", self._ws)
        app.router.add_post("/upload", self._upload)
        app.router.add_get("/api/edges", self._edges)
        app.router.add_get("/api/health", self._health)
        app.on_shutdown.append(self._shutdown)
        return app

    async def _shutdown(self, app):
        for tab in list(self.tabs.values()):
            await tab.ws.close()

    def warm(self):
        """Open the first case now (before the first tab connects)."""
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
        """Serve until interrupted. ``ready(url)`` is called once the port listens."""
        from aiohttp import web

        async def main():
            runner = web.AppRunner(self.web_app())
            await runner.setup()
            site = web.TCPSite(runner, host, int(port))
            await site.start()
            if ready is not None:
                ready(f"http://{host}:{port}/")
            try:
                await asyncio.Event().wait()
            finally:
                await runner.cleanup()

        try:
            asyncio.run(main())
        finally:
            self.close()


def _state_json(state):
    return {"file": state.file, "camera": state.camera, "selection": list(state.selection),
            "pattern": state.pattern, "color_by": state.color_by, "mode": state.mode,
            "threshold": state.threshold, "tumours": state.tumours, "path": state.path}
