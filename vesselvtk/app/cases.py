"""Cases of ``vesselvtk serve``: a tree with its :class:`~vesselvtk.views.LinkedViews`,
shared by every tab that looks at it.

A :class:`Case` holds one off-screen ``LinkedViews`` window (3D view left, 2D graph
right). :meth:`Case.frame` applies a tab's :class:`~vesselvtk.app.state.ViewState` to it
(camera, selection, pattern, colour code, layout mode, threshold, toggles: only what
differs from the last tab's), renders and returns the two views as JPEG bytes. All calls
into a case run on the server's one render thread (VTK's OpenGL context is single
threaded).

Examples
--------
>>> from vesselvtk.app.cases import load_case
>>> case = load_case("sample", size=256)                  # doctest: +SKIP
>>> jpeg3d, jpeg2d = case.frame(case.default_state())     # doctest: +SKIP
>>> case.close()                                          # doctest: +SKIP
"""

from __future__ import annotations

import io
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .state import ViewState

__all__ = ["Case", "load_case", "TREE_SUFFIXES", "CaseError"]

#: Tree files the page can open.
TREE_SUFFIXES = (".swc", ".vtp", ".vtk", ".tre", ".json")


class CaseError(ValueError):
    """A file the server cannot show (names the file and the reason)."""


def _jpeg(rgb, quality=88):
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


class Case:
    """One tree on the server, its linked views and the risk scalar of its threshold.

    Parameters
    ----------
    key : str
        The name tabs use in their URL (``file=KEY``).
    lv : LinkedViews
        Off-screen linked views of the tree.
    risk : str
        Per-edge scalar of the threshold slider (``surface``, ``path`` or ``radius``).
    threshold : float
        Default threshold.
    threshold_range : (float, float)
        Slider range.
    color_by : str
        Default colour code.
    source : str, optional
        The tree file (None for the sample).
    units : str, optional
        Unit of lengths, radii and distances (``"mm"`` for the sample); None: the file's
        own, not known (no reader gives units).

    Examples
    --------
    >>> case = load_case("sample", size=256)                  # doctest: +SKIP
    >>> case.risk, case.threshold                            # doctest: +SKIP
    ('surface', 15.0)
    """

    def __init__(self, key, lv, *, risk, threshold, threshold_range, color_by="layout",
                 source=None, units=None):
        from vtkmodules.vtkRenderingCore import vtkCamera

        self.key = str(key)
        self.lv = lv
        self.risk = risk
        self.threshold = float(threshold)
        self.threshold_range = (float(threshold_range[0]), float(threshold_range[1]))
        self.color_by = color_by
        self.source = source
        self.units = units
        self.mode = lv.mode  # the default layout (lv.mode follows the last tab's)
        self.n_edges = int(lv.tree.n_nodes - 1)
        c = lv.plotter.renderers[0].GetActiveCamera()
        self.home_camera = (*c.GetPosition(), *c.GetFocalPoint(), *c.GetViewUp(),
                            c.GetViewAngle())
        self._applied: dict = {}
        self._cam = vtkCamera()
        self.timings: dict = {}
        W, H = (int(v) for v in lv.plotter.window_size)
        self.size = (W // 2, H)

    # -- state -------------------------------------------------------------------------
    def default_state(self) -> ViewState:
        """The state a new tab opening this case starts with."""
        return ViewState(file=self.key, pattern="stipple" if self.risk else "none",
                         color_by=self.color_by, mode=self.mode, threshold=self.threshold)

    def color_names(self):
        """The colour codes this case offers."""
        return ["layout", "radius", "strahler", *self.lv.scalars]

    def check(self, state: ViewState, notes=None) -> ViewState:
        """``state`` with what this case cannot show replaced by its defaults (an unknown
        colour code, edge ids out of range), and the threshold clipped to the slider.
        ``notes``, a list, gets a line for each edge id dropped and each colour code
        replaced (the tab shows them)."""
        kw: dict = {}
        if state.color_by not in self.color_names():
            kw["color_by"] = self.color_by
            if notes is not None and state.color_by:
                notes.append(f"colour code {state.color_by!r} is not one of "
                             f"{', '.join(self.color_names())} ({self.key}): "
                             f"{self.color_by} instead")
        sel = tuple(e for e in state.selection if 1 <= int(e) <= self.n_edges
                    and self.lv.tree.parents[int(e)] >= 0)
        if sel != state.selection:
            kw["selection"] = sel
            if notes is not None:
                bad = [int(e) for e in state.selection if e not in sel]
                notes.append(f"URL key sel: no edge {', '.join(map(str, bad))} in {self.key} "
                             f"(edge ids 1..{self.n_edges})")
        thr = self.threshold if state.threshold is None else state.threshold
        lo, hi = self.threshold_range
        kw["threshold"] = float(min(max(thr, lo), hi))
        return replace(state, **kw)

    def camera_of(self, state: ViewState):
        return state.camera if state.camera is not None else self.home_camera

    def rotate(self, camera, dx, dy, zoom=1.0):
        """The camera after a drag of (dx, dy) pixels (azimuth / elevation, 0.4 degrees per
        pixel) and a zoom factor (dolly), as a 10-tuple."""
        c = self._cam
        c.SetPosition(*camera[0:3])
        c.SetFocalPoint(*camera[3:6])
        c.SetViewUp(*camera[6:9])
        c.SetViewAngle(camera[9])
        if dx:
            c.Azimuth(-0.4 * float(dx))
        if dy:
            c.Elevation(0.4 * float(dy))
            c.OrthogonalizeViewUp()
        if zoom != 1.0:
            c.Dolly(float(zoom))
        return (*c.GetPosition(), *c.GetFocalPoint(), *c.GetViewUp(), c.GetViewAngle())

    def _apply(self, state: ViewState):
        lv, done = self.lv, self._applied
        pattern = None if state.pattern == "none" else state.pattern
        if done.get("mode") != state.mode:
            lv.set_mode(state.mode)
            done["mode"] = state.mode
        if done.get("color_by") != state.color_by:
            lv.set_color_by(state.color_by)
            done["color_by"] = state.color_by
        where = f"{self.risk}<{state.threshold:.6g}" if self.risk else None
        if done.get("where") != where:
            lv.set_pattern_where(where)
            done["where"] = where
        if done.get("pattern") != pattern:
            lv.set_pattern(pattern)
            done["pattern"] = pattern
        if done.get("selection") != state.selection:
            lv.select(list(state.selection) or None)
            done["selection"] = state.selection
        ren = lv.plotter.renderers[0]
        for name, actor in ren.actors.items():
            if name.startswith("tumour_"):
                actor.SetVisibility(bool(state.tumours))
            elif name == "access_path":
                actor.SetVisibility(bool(state.path))
        cam = self.camera_of(state)
        vc = ren.GetActiveCamera()
        vc.SetPosition(*cam[0:3])
        vc.SetFocalPoint(*cam[3:6])
        vc.SetViewUp(*cam[6:9])
        vc.SetViewAngle(cam[9])

    def frame(self, state: ViewState, *, views=("3d", "2d"), quality=88):
        """Apply ``state``, render, and return the JPEG bytes of the asked views (a tuple in
        the order of ``views``)."""
        t0 = time.perf_counter()
        self._apply(state)
        ren2d = self.lv.plotter.renderers[1]
        if "2d" not in views:  # a drag: the 2D view's half of the window is not read
            ren2d.DrawOff()
        try:
            rgb = self.lv.screenshot()  # renders (re-traces where the camera changed)
        finally:
            ren2d.DrawOn()
        t1 = time.perf_counter()
        w = rgb.shape[1] // 2
        out = tuple(_jpeg(rgb[:, :w] if v == "3d" else rgb[:, w:], quality) for v in views)
        self.timings = {"render": 1e3 * (t1 - t0), "encode": 1e3 * (time.perf_counter() - t1),
                        **{f"lv_{k}": v for k, v in self.lv.timings.items()}}
        return out

    def pick(self, state: ViewState, view: str, x: float, y: float):
        """Edge id under image pixel (x, y) (origin top left) of the ``view`` ("3d" or
        "2d") as ``state`` shows it, or None."""
        self._apply(state)
        self.lv.render()
        W, H = self.size
        if not (0 <= x < W and 0 <= y < H):
            return None
        wx = float(x) + (W if view == "2d" else 0)
        return self.lv.pick(wx, H - 1 - float(y))

    def edge_positions(self, state: ViewState, limit=None, view="2d"):
        """Image pixel positions (origin top left of the view) where a click picks an edge:
        ``[(edge, x, y), ...]`` (for tests and users' automation). In 2D: graph line
        midpoints that pick their own edge, longest lines first; in 3D: pixels on a 4 px
        grid whose 3 x 3 neighbourhood shows one edge only."""
        if limit is not None and limit <= 0:
            return []
        self._apply(state)
        self.lv.render()
        W, H = self.size
        if view == "3d":
            out3 = []
            for y in range(4, H - 4, 4):
                for x in range(4, W - 4, 4):
                    e = self.lv.pick(x, H - 1 - y)
                    if e is None:
                        continue
                    if all(self.lv.pick(x + dx, H - 1 - y - dy) == e
                           for dx in (-1, 0, 1) for dy in (-1, 0, 1)):
                        out3.append((int(e), float(x) + 0.5, float(y) + 0.5))
                        if limit is not None and len(out3) >= limit:
                            return out3
            return out3
        pts = self.lv.graph_display_points()
        g = self.lv.graph
        lines = np.asarray(g.lines).reshape(-1, 3)[:, 1:]
        seg = np.asarray(g.cell_data["segment"], np.int64)
        a, b = pts[lines[:, 0]], pts[lines[:, 1]]
        order = np.argsort(-np.linalg.norm(b - a, axis=1))
        out = []
        for k in order:
            m = 0.5 * (a[k] + b[k])
            e = self.lv.pick(float(m[0]), float(m[1]))
            if e == int(seg[k]):
                out.append((int(e), float(m[0] - W), float(H - m[1])))
                if limit is not None and len(out) >= limit:
                    break
        return out

    def info(self, edge):
        """The side panel text of ``edge``'s branch, with the units of its lengths, radii and
        wall distances: after each number where the case knows them (``mm``, the sample),
        else a last line saying they are the file's."""
        if self.units:
            return self.lv.info(int(edge), units=self.units)
        return self.lv.info(int(edge)) + "\n(lengths, radii, distances: file units)"

    def close(self):
        self.lv.close()


def load_case(source, *, key=None, size=512, resolution=128, surfaces=(), path=None,
              progress=None) -> Case:
    """Open a case: ``"sample"`` (the shipped liver scene: tumours, access path, organ,
    coloured by the wall distance to the tumours, stippled within 15 mm) or a tree file
    (``.swc .vtp .vtk .tre .json``) with optional tumour ``surfaces`` and access ``path``.

    Parameters
    ----------
    source : str or path
    key : str, optional
        Default: ``"sample"`` or the file name.
    size : int, default: 512
        Pixel size of each (square) view.
    resolution : int, default: 128
        SDF voxels along the longest axis.
    surfaces : sequence of paths
    path : path, optional
    progress : callable, optional
        ``progress(fraction, text)``, called at each stage (reading, layout, SDF, views).

    Returns
    -------
    Case

    Raises
    ------
    CaseError
        A file that is missing, of an unknown kind or not a tree (the message names it).

    Examples
    --------
    >>> from vesselvtk.app.cases import load_case
    >>> load_case("nothing.txt")
    Traceback (most recent call last):
    ...
    vesselvtk.app.cases.CaseError: nothing.txt: not a tree file (.swc .vtp .vtk .tre .json)
    """
    import pyvista as pv

    from ..io import read_tree
    from ..io.surfaces import read_surface, split_surfaces
    from ..layout import layout_tree
    from ..samples import sample_path
    from ..sdf import SkeletonSDF
    from ..views import LinkedViews

    report = progress or (lambda f, t: None)
    size = int(size)
    if size < 64:
        raise CaseError(f"view size must be at least 64 pixels, got {size}")
    tumours, organ, pathmesh = [], None, None
    sample = str(source) == "sample"
    if sample:
        src = sample_path("liver_portal.swc")
        tumours = split_surfaces(pv.read(sample_path("tumours.vtp")))
        pathmesh = pv.read(sample_path("access_path.vtp"))
        organ = pv.read(sample_path("liver_surface.vtp"))
        name = "sample"
    else:
        src = Path(source)
        name = src.name
        if src.suffix.lower() not in TREE_SUFFIXES:
            raise CaseError(f"{name}: not a tree file ({' '.join(TREE_SUFFIXES)})")
        if not src.is_file():
            raise CaseError(f"{name}: no such file")
        try:
            for s in surfaces or ():
                tumours.extend(split_surfaces(read_surface(s, "surface")))
            if path is not None:
                pathmesh = read_surface(path, "path")
        except (OSError, ValueError) as err:
            raise CaseError(str(err)) from None
    report(0.05, f"reading {name}")
    try:
        tree = read_tree(src)
    except Exception as err:  # any reader failure is the file's fault
        raise CaseError(_own_name(err, src, name)) from None
    if tree.n_nodes < 2:
        raise CaseError(f"{name}: a tree needs at least one edge, got {tree.n_nodes} node(s)")
    report(0.2, f"layout of {tree.n_nodes - 1} edges")
    layout = layout_tree(tree)
    report(0.35, f"SDF at {int(resolution)} voxels")
    sdf = SkeletonSDF(tree, resolution=int(resolution))
    report(0.85, "linked views")
    if tumours:
        risk, thr, rng, color = "surface", 15.0, (0.0, 60.0), "surface"
    elif pathmesh is not None:
        risk, thr, rng, color = "path", 30.0, (0.0, 80.0), "path"
    else:
        r = np.asarray(tree.radii, float)
        risk, color = "radius", "layout"
        rng = (float(r.min()), float(r.max()))
        thr = float(np.median(r))
    lv = LinkedViews(tree, size=(2 * size, size), tumours=tumours, path=pathmesh,
                     organ=organ, layout=layout, sdf=sdf, off_screen=True,
                     color_by=color, pattern_where=f"{risk}<{thr:.6g}",
                     clim=(0.0, 60.0) if sample else None)
    report(1.0, "ready")
    return Case(key or name, lv, risk=risk, threshold=thr, threshold_range=rng,
                color_by=color, source=None if sample else str(src),
                units="mm" if sample else None)


def _own_name(err, src, name):
    """A reader's message about ``src`` naming the file by ``name`` only, once (the server's
    folder stays out of it: ``cycle.swc:3: ...``, not ``cycle.swc: /tmp/.../cycle.swc:3:``).

    Examples
    --------
    >>> _own_name(ValueError("/tmp/up/a.swc:3: bad line"), Path("/tmp/up/a.swc"), "a.swc")
    'a.swc:3: bad line'
    >>> _own_name(ValueError("no root"), Path("/tmp/up/a.swc"), "a.swc")
    'a.swc: no root'
    """
    msg = str(err)
    for form in {str(src), str(Path(src).resolve()), Path(src).as_posix()}:
        msg = msg.replace(form, name)
    return msg if msg.startswith(name) else f"{name}: {msg}"
