"""The page of ``vesselvtk serve``: a trame layout of ``trame.widgets.html`` elements, its
CSS (``trame.widgets.client.Style``) and the tab's script (``trame.widgets.client.Script``).

Stable element ids for tests and users' automation: ``#view3d`` and ``#view2d`` (the two
views, ``<img>`` elements whose ``data-frames`` attribute counts the frames shown),
``#selection`` (the side panel text of the selected branch: ``edge <id>  branch <b> ...``),
``#pattern``, ``#color``, ``#mode``, ``#threshold`` (a range input), ``#threshold-value``,
``#tumours``, ``#path``, ``#reset``, ``#files``, ``#upload`` (a file input),
``#progress-box`` / ``#progress`` (shown while an upload builds), ``#progress-text``,
``#message`` (errors), ``#units`` (the unit of the threshold and of the panel's lengths:
``mm`` for the sample, ``(file units)`` for a file, whose readers give none).

Per-tab state: trame's shared ``state`` is one per server, so what differs between tabs
lives in the tab. The keys in :data:`CLIENT_KEYS` are trame *client-only* state
(``state.client_only``): the server gives their first values, each tab then changes its
own copy and none is sent back. The JPEG answers go straight to the two ``<img>`` (data
URLs; no state, no re-render of the template a frame). ``window.vv`` holds the tab's view
state (a :class:`~vesselvtk.app.state.ViewState` as JSON and its URL query), its id and
the drag-to-frame latencies, trigger round trips and answer-to-image times (ms); every
request to the server carries the tab's URL query (see :mod:`vesselvtk.app.server`).

Examples
--------
>>> from vesselvtk.app.page import CLIENT_KEYS, SCRIPT
>>> "vv_panel" in CLIENT_KEYS and "window.trame" in SCRIPT
True
"""

from __future__ import annotations

__all__ = ["CLIENT_KEYS", "SCRIPT", "CSS", "build_page"]

#: trame state keys each tab keeps for itself (client-only) and their first values.
CLIENT_KEYS = {
    "vv_panel": "no selection", "vv_title": "linked 3D + 2D views", "vv_stats": "",
    "vv_message": "", "vv_progress_on": False, "vv_progress_value": 0.0,
    "vv_progress_text": "",
    "vv_file": "sample", "vv_files": ["sample"], "vv_pattern": "stipple",
    "vv_patterns": ["none", "stipple", "hatch", "grid"], "vv_color": "layout",
    "vv_colors": ["layout"], "vv_mode": "radial", "vv_threshold": 15.0, "vv_thr_lo": 0.0,
    "vv_thr_hi": 60.0, "vv_thr_key": "", "vv_risk": "surface", "vv_units": "mm",
    "vv_tumours": True,
    "vv_path": True,
    "vv_has_tumours": False, "vv_has_path": False,
}

CSS = """
 body { font: 14px/1.35 system-ui, sans-serif; margin: 0; background: #f4f4f2; color: #222; }
 .vv-header { padding: 6px 12px; background: #2b3a4a; color: #fff; font-weight: 600; }
 .vv-header span { font-weight: 400; opacity: .8; margin-left: 1em; }
 .vv-main { display: flex; gap: 8px; padding: 8px; align-items: flex-start; }
 .vv-view { width: __SIZE__px; height: __SIZE__px; background: #fff; border: 1px solid #bbb;
            user-select: none; -webkit-user-drag: none; display: block; touch-action: none; }
 #view3d { cursor: grab; } #view3d:active { cursor: grabbing; } #view2d { cursor: crosshair; }
 .vv-main figure { margin: 0; width: calc(__SIZE__px + 2px); }
 .vv-main figcaption { font-size: 12px; color: #555; padding: 2px 0; }
 .vv-aside { width: 300px; background: #fff; border: 1px solid #bbb; padding: 8px 10px; }
 .vv-aside label { display: block; margin: 6px 0 2px; font-size: 12px; color: #444; }
 .vv-aside select, .vv-aside input[type=range] { width: 100%; }
 #selection { white-space: pre-wrap; font: 12px/1.4 ui-monospace, monospace;
              background: #fffbe8; border: 1px solid #e0d8a8; padding: 6px; min-height: 4.2em;
              margin: 4px 0 8px; }
 #message { color: #a00; background: #fdecec; border: 1px solid #e4aaaa; padding: 6px;
            margin-top: 8px; white-space: pre-wrap; }
 #progress-box { margin-top: 6px; } #progress { width: 100%; }
 .vv-row { display: flex; gap: 10px; } .vv-row label { display: inline; }
 #stats { font-size: 11px; color: #777; margin-top: 8px; }
"""

#: The tab's script: events -> ``trame.trigger("vv_frame", ...)`` (one request in flight
#: per tab, later events merged into the next), answers -> client-only state and URL.
SCRIPT = r"""
(function () {
"use strict";
if (window.vesselvtk) return;
const vv = window.vv = {
  tab: Math.random().toString(36).slice(2, 10) + Date.now().toString(36),
  state: null, query: location.search.replace(/^\?/, ""), latencies: [], seq: 0,
  sent: new Map(), connected: true, errors: [], progressSeen: [], progressLive: [], timings: {},
  options: null, lastStateSeq: 0, roundTrips: [], displays: [], answered: 0, shown3d: 0,
  shown2d: 0, hello: false};
const pending = {dx: 0, dy: 0, zoom: 1, events: []};
let busy = false, frameSeq = 0, statsText = "", statsTimer = null;
const T = () => window.trame;
function put(values) {  // only what changed: each change re-renders the template
  const changed = {}, st = T().state;
  let n = 0;
  for (const [k, v] of Object.entries(values)) {
    if (JSON.stringify(st.get(k)) !== JSON.stringify(v)) { changed[k] = v; n += 1; }
  }
  if (n) st.update(changed);
}
function showMessage(text) {
  put({vv_message: text || ""});
  if (text) vv.errors.push(text);
}
function progress(value, text) {
  if (text && vv.progressSeen[vv.progressSeen.length - 1] !== text) vv.progressSeen.push(text);
  if (value === null || value === undefined) { put({vv_progress_on: false}); return; }
  put({vv_progress_on: true, vv_progress_value: Math.max(0, value), vv_progress_text: text || ""});
}
function send(ev) {
  vv.seq += 1;
  if (ev.type === "drag") { pending.dx += ev.dx; pending.dy += ev.dy; }
  else if (ev.type === "zoom") { pending.zoom *= ev.factor; }
  else pending.events.push(ev);
  pump();
  return vv.seq;
}
function take() {
  const evs = [];
  if (pending.dx || pending.dy || pending.zoom !== 1)
    evs.push({type: "drag", dx: pending.dx, dy: pending.dy, zoom: pending.zoom});
  evs.push(...pending.events);
  pending.dx = 0; pending.dy = 0; pending.zoom = 1; pending.events = [];
  return evs;
}
function pump() {
  if (busy || !T() || !vv.hello) return;
  const evs = take();
  if (!evs.length) return;
  busy = true;
  const seq = vv.seq, t0 = performance.now();
  T().trigger("vv_frame", [vv.tab, vv.query, evs, seq])
    .then((ans) => { vv.roundTrips.push(performance.now() - t0); answer(ans, seq); })
    .catch((err) => showMessage("request failed: " + (err && err.message || err)))
    .finally(() => { busy = false; pump(); });
}
function answer(ans, seq) {
  if (!ans) return;
  if (ans.error) showMessage(ans.error);
  if (ans.state) {
    const s = ans.state, o = ans.options;
    vv.state = s; vv.query = ans.query; vv.options = o; vv.timings = ans.timings || {};
    vv.lastStateSeq = seq;
    history.replaceState(null, "", location.pathname + "?" + ans.query);
    const tm = vv.timings;
    put({vv_panel: ans.panel, vv_file: s.file, vv_files: o.files, vv_pattern: s.pattern,
         vv_patterns: o.patterns, vv_color: s.color_by, vv_colors: o.color_by,
         vv_mode: s.mode, vv_threshold: s.threshold, vv_thr_lo: o.threshold_range[0],
         vv_thr_hi: o.threshold_range[1],
         vv_thr_key: o.threshold_range.join(":"), vv_risk: o.risk,
         vv_units: o.units || "(file units)", vv_tumours: s.tumours,
         vv_path: s.path, vv_has_tumours: o.tumours, vv_has_path: o.path,
         vv_title: s.file + " (" + o.edges + (o.edges === 1 ? " edge)" : " edges)")});
    // the timings line at most twice a second, the last frame's always
    statsText = "frame " + (tm.render || 0).toFixed(0) + " ms (trace " +
      (tm.lv_trace || 0).toFixed(0) + " ms), jpeg " + (tm.encode || 0).toFixed(0) + " ms";
    if (!statsTimer) {
      put({vv_stats: statsText});
      statsTimer = setTimeout(() => { statsTimer = null; put({vv_stats: statsText}); }, 500);
    }
  }
  // the JPEGs go straight to their <img> as data: URLs (no state, no re-render of the
  // template; a blob: URL would take each frame through the browser's blob registry once
  // more, after wslink's client has already received the message as a Blob)
  const frames = ans.frames || {};
  for (const view of ["3d", "2d"]) {
    if (!frames[view]) continue;
    if (view === "3d") { frameSeq = seq; vv.answered = performance.now(); }
    document.getElementById("view" + view).src = "data:image/jpeg;base64," + frames[view];
  }
}
function loaded(view, ev) {
  const img = ev.target;
  if (view === "3d") {
    vv.shown3d += 1;
    const now = performance.now();
    for (const [s, t] of vv.sent) {
      if (s <= frameSeq) { vv.latencies.push(now - t); vv.sent.delete(s); }
    }
    img.dataset.seq = String(frameSeq);
    img.dataset.frames = String(vv.shown3d);
    vv.displays.push(now - vv.answered);
  } else {
    vv.shown2d += 1;
    img.dataset.frames = String(vv.shown2d);
  }
}
function imgXY(img, ev) {
  return [ev.offsetX * img.naturalWidth / img.clientWidth,
          ev.offsetY * img.naturalHeight / img.clientHeight];
}
let drag = null;
function down(ev) {
  drag = {x: ev.clientX, y: ev.clientY, moved: 0};
  ev.target.setPointerCapture(ev.pointerId); ev.preventDefault();
}
function move(ev) {
  if (!drag) return;
  const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
  if (!dx && !dy) return;
  drag.x = ev.clientX; drag.y = ev.clientY; drag.moved += Math.abs(dx) + Math.abs(dy);
  const s = send({type: "drag", dx: dx, dy: dy}); vv.sent.set(s, performance.now());
}
function up(ev) {
  if (drag && drag.moved < 3) {
    const [x, y] = imgXY(ev.target, ev); send({type: "click", view: "3d", x: x, y: y});
  }
  drag = null;
}
function wheel(ev) {
  ev.preventDefault();
  const s = send({type: "zoom", factor: Math.pow(1.1, -ev.deltaY / 100)});
  vv.sent.set(s, performance.now());
}
function click2d(ev) {
  const [x, y] = imgXY(ev.target, ev); send({type: "click", view: "2d", x: x, y: y});
}
function set(key, value) { send({type: "set", key: key, value: value}); }
function reset() { send({type: "reset"}); }
async function upload(ev) {
  const input = ev.target, f = input.files && input.files[0];
  if (!f) return;
  showMessage(""); progress(0.02, "uploading " + f.name);
  uploading = true;
  try {
    const r = await T().trigger("vv_upload", [vv.tab, f]);
    uploading = false;
    for (const t of (r && r.stages) || []) {
      if (!vv.progressSeen.includes(t)) vv.progressSeen.push(t);
    }
    progress(null);
    if (!r || !r.ok) showMessage((r && r.error) || ("upload of " + f.name + " failed"));
    else set("file", r.file);
  } catch (err) {
    uploading = false;
    progress(null);
    showMessage("upload of " + f.name + " failed: " + (err && err.message || err));
  }
  input.value = "";
}
let uploading = false;
function onProgress(p) {  // the shared state key: every tab hears it, shows only its own
  // (trame publishes state changes in batches, the last may come after the answer)
  if (uploading && p && p.tab === vv.tab && p.value !== null && p.value !== undefined) {
    vv.progressLive.push(p.text);
    progress(p.value, p.text);
  }
}
function start() {
  if (!T() || !T().state || !document.getElementById("view3d")) { setTimeout(start, 20); return; }
  T().state.watch(["vv_progress"], onProgress);
  vv.hello = true;
  send({type: "hello"});
}
window.vesselvtk = {down, move, up, wheel, click2d, set, reset, upload, loaded};
start();
})();
"""


def _for(target):
    return {"for": target}


def build_page(server, size=512):
    """Build the page of ``server`` (a trame server): a ``trame.ui.html.DivLayout`` with the
    two views, the side panel and the tab's script; returns the layout.

    Examples
    --------
    >>> from trame.app import get_server
    >>> layout = build_page(get_server("page-demo", client_type="vue3"), 256)
    >>> 'id="view3d"' in layout.html and 'id="selection"' in layout.html
    True
    """
    from trame.ui.html import DivLayout
    from trame.widgets import client, html

    state = server.state
    for key, value in CLIENT_KEYS.items():
        state.setdefault(key, value)
    state.client_only(*CLIENT_KEYS)
    state.setdefault("vv_progress", None)
    state.trame__title = "vesselvtk serve"
    js = "window.vesselvtk."
    with DivLayout(server) as layout:
        client.Style(CSS.replace("__SIZE__", str(int(size))))
        html.Div('vesselvtk serve<span id="title">{{ vv_title }}</span>', classes="vv-header")
        with html.Div(classes="vv-main"):
            with html.Figure():
                html.Img(id="view3d", classes="vv-view", alt="3D view", draggable="false",
                         raw_attrs=['data-frames="0"',
                                    f'@pointerdown="{js}down($event)"',
                                    f'@pointermove="{js}move($event)"',
                                    f'@pointerup="{js}up($event)"',
                                    f'@wheel="{js}wheel($event)"',
                                    f'@load="{js}loaded(\'3d\', $event)"'])
                html.Figcaption("3D: drag to rotate, wheel to zoom, click a vessel to select "
                                "its branch")
            with html.Figure():
                html.Img(id="view2d", classes="vv-view", alt="2D graph", draggable="false",
                         raw_attrs=['data-frames="0"',
                                    f'@click="{js}click2d($event)"',
                                    f'@load="{js}loaded(\'2d\', $event)"'])
                html.Figcaption("2D graph: click a line to select its branch")
            with html.Div(classes="vv-aside"):
                html.Div("<b>Selection</b>")
                html.Div("{{ vv_panel }}", id="selection")
                html.Label("Pattern", **_for("pattern"))
                with html.Select(id="pattern", v_model="vv_pattern",
                                 change=f"{js}set('pattern', $event.target.value)"):
                    html.Option("{{ p }}", v_for="p in vv_patterns", key="p", value=("p",))
                html.Label("Colour by", **_for("color"))
                with html.Select(id="color", v_model="vv_color",
                                 change=f"{js}set('color_by', $event.target.value)"):
                    html.Option("{{ c }}", v_for="c in vv_colors", key="c", value=("c",))
                html.Label("Layout", **_for("mode"))
                with html.Select(id="mode", v_model="vv_mode",
                                 change=f"{js}set('mode', $event.target.value)"):
                    html.Option("radial", value="radial")
                    html.Option("linear", value="linear")
                html.Label('Risk threshold: <span id="risk-name">{{ vv_risk }}</span> &lt; '
                           '<span id="threshold-value">{{ Number(vv_threshold).toFixed(1) }}'
                           '</span> <span id="units">{{ vv_units }}</span>',
                           **_for("threshold"))
                # keyed by its range: a new range re-mounts the slider, so the range is set
                # before the value (which the browser would clip to the old range)
                html.Input(id="threshold", type="range", step="any", min=("vv_thr_lo",),
                           max=("vv_thr_hi",), v_model_number="vv_threshold",
                           key=("vv_thr_key",),
                           change=f"{js}set('threshold', Number($event.target.value))")
                with html.Div(classes="vv-row", style="margin-top:6px"):
                    with html.Span():
                        html.Input(id="tumours", type="checkbox", v_model="vv_tumours",
                                   disabled=("!vv_has_tumours",),
                                   change=f"{js}set('tumours', $event.target.checked)")
                        html.Label("tumours", **_for("tumours"))
                    with html.Span():
                        html.Input(id="path", type="checkbox", v_model="vv_path",
                                   disabled=("!vv_has_path",),
                                   change=f"{js}set('path', $event.target.checked)")
                        html.Label("access path", **_for("path"))
                with html.Div(style="margin-top:8px"):
                    html.Button("reset camera", id="reset", click=f"{js}reset()")
                html.Label("Case", **_for("files"))
                with html.Select(id="files", v_model="vv_file",
                                 change=f"{js}set('file', $event.target.value)"):
                    html.Option("{{ f }}", v_for="f in vv_files", key="f", value=("f",))
                html.Label("Open a tree file (.swc .vtp .vtk .tre .json)", **_for("upload"))
                html.Input(id="upload", type="file", accept=".swc,.vtp,.vtk,.tre,.json",
                           change=f"{js}upload($event)")
                with html.Div(id="progress-box", v_show="vv_progress_on"):
                    html.Progress(id="progress", max=1, value=("vv_progress_value",))
                    html.Div("{{ vv_progress_text }}", id="progress-text")
                html.Div("{{ vv_message }}", id="message", role="alert",
                         v_show="vv_message")
                html.Div("{{ vv_stats }}", id="stats")
        client.Script(SCRIPT)
    return layout
