"""The page of ``vesselvtk serve`` (HTML, CSS and the tab's JavaScript in one string).

Stable element ids for tests and users' automation: ``#view3d`` and ``#view2d`` (the two
views, ``<img>`` elements whose ``data-frames`` attribute counts the frames shown),
``#selection`` (the side panel text of the selected branch: ``edge <id>  branch <b> ...``),
``#pattern``, ``#color``, ``#mode``, ``#threshold`` (a range input), ``#threshold-value``,
``#tumours``, ``#path``, ``#reset``, ``#files``, ``#upload`` (a file input),
``#progress`` (shown while an upload builds), ``#progress-text``, ``#message`` (errors).
``window.vv`` holds the tab's state and the drag-to-frame latencies (ms).

Examples
--------
>>> from vesselvtk.app.page import PAGE
>>> 'id="view3d"' in PAGE and 'id="selection"' in PAGE
True
"""

from __future__ import annotations

__all__ = ["PAGE"]

PAGE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>vesselvtk serve</title>
<style>
 body { font: 14px/1.35 system-ui, sans-serif; margin: 0; background: #f4f4f2; color: #222; }
 header { padding: 6px 12px; background: #2b3a4a; color: #fff; font-weight: 600; }
 header span { font-weight: 400; opacity: .8; margin-left: 1em; }
 main { display: flex; gap: 8px; padding: 8px; align-items: flex-start; }
 .view { width: __SIZE__px; height: __SIZE__px; background: #fff; border: 1px solid #bbb;
         user-select: none; -webkit-user-drag: none; display: block; }
 #view3d { cursor: grab; } #view3d:active { cursor: grabbing; } #view2d { cursor: crosshair; }
 figure { margin: 0; } figcaption { font-size: 12px; color: #555; padding: 2px 0; }
 aside { width: 300px; background: #fff; border: 1px solid #bbb; padding: 8px 10px; }
 aside label { display: block; margin: 6px 0 2px; font-size: 12px; color: #444; }
 aside select, aside input[type=range] { width: 100%; }
 #selection { white-space: pre-wrap; font: 12px/1.4 ui-monospace, monospace; background: #fffbe8;
              border: 1px solid #e0d8a8; padding: 6px; min-height: 4.2em; margin: 4px 0 8px; }
 #message { color: #a00; background: #fdecec; border: 1px solid #e4aaaa; padding: 6px;
            margin-top: 8px; display: none; white-space: pre-wrap; }
 #progress-box { display: none; margin-top: 6px; } #progress { width: 100%; }
 .row { display: flex; gap: 10px; } .row label { display: inline; }
 #stats { font-size: 11px; color: #777; margin-top: 8px; }
</style></head>
<body>
<header>vesselvtk serve<span id="title">linked 3D + 2D views</span></header>
<main>
 <figure><img id="view3d" class="view" alt="3D view" draggable="false" data-frames="0">
  <figcaption>3D: drag to rotate, wheel to zoom, click a vessel to select its branch</figcaption></figure>
 <figure><img id="view2d" class="view" alt="2D graph" draggable="false" data-frames="0">
  <figcaption>2D graph: click a line to select its branch</figcaption></figure>
 <aside>
  <div><b>Selection</b></div>
  <div id="selection">no selection</div>
  <label for="pattern">Pattern</label>
  <select id="pattern"></select>
  <label for="color">Colour by</label>
  <select id="color"></select>
  <label for="mode">Layout</label>
  <select id="mode"><option value="radial">radial</option><option value="linear">linear</option></select>
  <label for="threshold">Risk threshold: <span id="risk-name">surface</span> &lt;
   <span id="threshold-value"></span></label>
  <input id="threshold" type="range" min="0" max="60" step="0.5" value="15">
  <div class="row" style="margin-top:6px">
   <span><input id="tumours" type="checkbox" checked> <label for="tumours">tumours</label></span>
   <span><input id="path" type="checkbox" checked> <label for="path">access path</label></span>
  </div>
  <div style="margin-top:8px"><button id="reset">reset camera</button></div>
  <label for="files">Case</label>
  <select id="files"></select>
  <label for="upload">Open a tree file (.swc .vtp .vtk .tre .json)</label>
  <input id="upload" type="file" accept=".swc,.vtp,.vtk,.tre,.json">
  <div id="progress-box"><progress id="progress"></progress><div id="progress-text"></div></div>
  <div id="message" role="alert"></div>
  <div id="stats"></div>
 </aside>
</main>
<script>
"use strict";
const $ = (id) => document.getElementById(id);
const v3 = $("view3d"), v2 = $("view2d");
const vv = window.vv = {tab: null, state: null, query: "", latencies: [], seq: 0,
                        sent: new Map(), connected: false, errors: [], progressSeen: []};
const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
ws.binaryType = "arraybuffer";
function send(msg) { vv.seq += 1; msg.seq = vv.seq; if (ws.readyState === 1) ws.send(JSON.stringify(msg)); return vv.seq; }
ws.onopen = () => { vv.connected = true; send({type: "hello", query: location.search}); };
ws.onclose = () => { vv.connected = false; showMessage("connection to the server closed"); };
function showMessage(text) { const m = $("message"); m.textContent = text; m.style.display = text ? "block" : "none"; if (text) vv.errors.push(text); }
function showProgress(value, text) {
  const box = $("progress-box"), bar = $("progress");
  if (text) vv.progressSeen.push(text);
  if (value === null || value === undefined) { box.style.display = "none"; return; }
  box.style.display = "block";
  if (value < 0) bar.removeAttribute("value"); else { bar.max = 1; bar.value = value; }
  $("progress-text").textContent = text || "";
}
function fillSelect(sel, names, value) {
  const cur = Array.from(sel.options).map((o) => o.value).join("|");
  if (cur !== names.join("|")) { sel.innerHTML = ""; for (const n of names) { const o = document.createElement("option"); o.value = n; o.textContent = n; sel.appendChild(o); } }
  sel.value = value;
}
ws.onmessage = (ev) => {
  if (typeof ev.data !== "string") {
    const dv = new DataView(ev.data), view = dv.getUint8(0), seq = dv.getUint32(1, true);
    const img = view === 0 ? v3 : v2;
    const url = URL.createObjectURL(new Blob([new Uint8Array(ev.data, 5)], {type: "image/jpeg"}));
    const old = img.dataset.url;
    img.onload = () => {
      if (old) URL.revokeObjectURL(old);
      img.dataset.frames = String(Number(img.dataset.frames) + 1);
      img.dataset.seq = String(seq);
      if (view === 0) {
        const now = performance.now();
        for (const [s, t] of vv.sent) { if (s <= seq) { vv.latencies.push(now - t); vv.sent.delete(s); } }
      }
    };
    img.dataset.url = url; img.src = url;
    return;
  }
  const msg = JSON.parse(ev.data);
  if (msg.type === "tab") { vv.tab = msg.id; }
  else if (msg.type === "error") { showMessage(msg.message); }
  else if (msg.type === "progress") { showProgress(msg.value, msg.text); }
  else if (msg.type === "state") {
    const s = msg.state, o = msg.options;
    vv.state = s; vv.query = msg.query; vv.options = o; vv.timings = msg.timings; vv.lastStateSeq = msg.seq;
    history.replaceState(null, "", "?" + msg.query);
    $("selection").textContent = msg.panel;
    fillSelect($("pattern"), o.patterns, s.pattern);
    fillSelect($("color"), o.color_by, s.color_by);
    fillSelect($("files"), o.files, s.file);
    $("mode").value = s.mode;
    const t = $("threshold"), [lo, hi] = o.threshold_range;
    t.min = lo; t.max = hi; t.step = "any"; t.value = s.threshold;
    $("threshold-value").textContent = Number(s.threshold).toFixed(1);
    $("risk-name").textContent = o.risk;
    $("tumours").checked = s.tumours; $("tumours").disabled = !o.tumours;
    $("path").checked = s.path; $("path").disabled = !o.path;
    $("title").textContent = s.file + " (" + o.edges + " edges)";
    const tm = msg.timings || {};
    $("stats").textContent = "frame " + (tm.render || 0).toFixed(0) + " ms (trace " + (tm.lv_trace || 0).toFixed(0) + " ms), jpeg " + (tm.encode || 0).toFixed(0) + " ms";
  }
};
function imgXY(img, ev) { return [ev.offsetX * img.naturalWidth / img.clientWidth, ev.offsetY * img.naturalHeight / img.clientHeight]; }
let drag = null;
v3.addEventListener("pointerdown", (ev) => { drag = {x: ev.clientX, y: ev.clientY, moved: 0}; v3.setPointerCapture(ev.pointerId); ev.preventDefault(); });
v3.addEventListener("pointermove", (ev) => {
  if (!drag) return;
  const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
  if (!dx && !dy) return;
  drag.x = ev.clientX; drag.y = ev.clientY; drag.moved += Math.abs(dx) + Math.abs(dy);
  const s = send({type: "drag", dx: dx, dy: dy}); vv.sent.set(s, performance.now());
});
v3.addEventListener("pointerup", (ev) => {
  if (drag && drag.moved < 3) { const [x, y] = imgXY(v3, ev); send({type: "click", view: "3d", x: x, y: y}); }
  drag = null;
});
v3.addEventListener("wheel", (ev) => { ev.preventDefault(); const s = send({type: "zoom", factor: Math.pow(1.1, -ev.deltaY / 100)}); vv.sent.set(s, performance.now()); }, {passive: false});
v2.addEventListener("click", (ev) => { const [x, y] = imgXY(v2, ev); send({type: "click", view: "2d", x: x, y: y}); });
$("pattern").addEventListener("change", (ev) => send({type: "set", key: "pattern", value: ev.target.value}));
$("color").addEventListener("change", (ev) => send({type: "set", key: "color_by", value: ev.target.value}));
$("mode").addEventListener("change", (ev) => send({type: "set", key: "mode", value: ev.target.value}));
$("files").addEventListener("change", (ev) => send({type: "set", key: "file", value: ev.target.value}));
$("threshold").addEventListener("input", (ev) => { $("threshold-value").textContent = Number(ev.target.value).toFixed(1); });
$("threshold").addEventListener("change", (ev) => send({type: "set", key: "threshold", value: Number(ev.target.value)}));
$("tumours").addEventListener("change", (ev) => send({type: "set", key: "tumours", value: ev.target.checked}));
$("path").addEventListener("change", (ev) => send({type: "set", key: "path", value: ev.target.checked}));
$("reset").addEventListener("click", () => send({type: "reset"}));
$("upload").addEventListener("change", (ev) => {
  const f = ev.target.files[0]; if (!f) return;
  showMessage(""); showProgress(0, "uploading " + f.name);
  const form = new FormData(); form.append("file", f, f.name);
  const xhr = new XMLHttpRequest();
  xhr.open("POST", "/upload?tab=" + encodeURIComponent(vv.tab || ""));
  xhr.upload.onprogress = (e) => { if (e.lengthComputable) showProgress(0.05 * e.loaded / e.total, "uploading " + f.name); };
  xhr.onload = () => {
    let r = {}; try { r = JSON.parse(xhr.responseText); } catch (e) { r = {ok: false, error: "upload failed (" + xhr.status + ")"}; }
    if (!r.ok) { showProgress(null); showMessage(r.error); }
    ev.target.value = "";
  };
  xhr.onerror = () => { showProgress(null); showMessage("upload of " + f.name + " failed: no answer from the server"); };
  xhr.send(form);
});
</script>
</body></html>
"""
