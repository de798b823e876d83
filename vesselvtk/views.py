"""Views: the linked 2D graph + 3D window, and the 2D overview graph alone.

:class:`LinkedViews` is the combined 2D and 3D view of the seed paper (Lichtenberg, Krayer,
Hansen, Mueller, Lawonn, VCBM 2019, sections 3.1, 5 and 6; Figs. 2, 10, 12) on one
``pyvista.Plotter`` of shape (1, 2):

* ``renderers[0]``, the 3D view: the traced frame of
  :class:`~vesselvtk.render.frame.FramePipeline` (S3-S5, shading, pattern) drawn by a
  full-viewport quad whose fragment shader writes the traced depth into the z-buffer
  (``gl_FragDepth``), so any mesh added to that renderer (tumours, the access path, a
  translucent organ, a user's own mesh) hides and is hidden correctly;
* ``renderers[1]``, the 2D view: the layout graph (Algorithm 1, line width by radius) over
  its pull-push background (:func:`~vesselvtk.render.background.layout_background`), which
  knows a 3D position per pixel and so is coloured by the same 3D quantity as the vessels.

Both views share one colour code (the layout's HSV or one colormap with one scalar bar), one
``pattern_where`` condition and one selection: a click in either view selects the branch
under the cursor in both.

:func:`plot_layout` draws the 2D graph alone (``vesselvtk layout -o X.png``).
"""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import numpy as np

from .camera import Camera, default_camera
from .layout import DEFAULT_ROOT_LENGTH, layout_tree
from .render.background import layout_background
from .render.frame import FramePipeline
from .render.view3d import has_display
from .render.selection import edge_selection, parse_where
from .render.shading import colormap_colors
from .analysis import path_distance, surface_distance
from .errors import TreeError

__all__ = ["LinkedViews", "plot_layout", "linked_views_png", "branch_labels", "PATTERNS",
           "HIGHLIGHT"]

#: The patterns the ``p`` key cycles through.
PATTERNS = (None, "stipple", "hatch", "grid")
#: Colour of the selection outline in both views (RGB in [0, 1]).
HIGHLIGHT = (1.0, 0.0, 0.8)   # magenta: not in viridis (whose near end is yellow), not the tumours' red
#: Radius in pixels within which a 2D pick finds a graph line.
PICK_RADIUS_2D = 3.0
#: Fraction of the 2D view's height kept below the graph for the scalar bar and its title
#: (when a scalar colours the views), so that no label is drawn over a vessel.
BAR_STRIP = 0.18

_LABEL_KEYS = ("name", "label", "names", "labels", "edge:name", "edge:label", "branch_name",
               "Name", "Label")
_SWC_LABEL = re.compile(r"^\s*#\s*(?:name|label)\s+(\d+)\s+(.+?)\s*$", re.IGNORECASE)


# ---------------------------------------------------------------------------------------
# branch names
# ---------------------------------------------------------------------------------------
def branch_labels(tree, labels=None) -> dict:
    """Names of branches, keyed by the tree edge id of the branch's last edge.

    A branch is a chain of the reduced tree T_r; an edge id is its child node's id.

    Sources, in this order (later ones do not override earlier ones):

    * ``labels``: a dict edge id -> name (any edge of the branch);
    * a string array in ``tree.point_data`` named ``name``, ``label``, ``edge:name`` or
      ``edge:label`` (a VTP string array, a JSON ``edge_data`` entry): the value at the
      branch's last node (or, where that is empty, any non-empty value on its chain);
    * an SWC comment table in ``tree.source``: lines ``# name SWC_ID TEXT`` or
      ``# label SWC_ID TEXT`` naming the edge that ends at sample ``SWC_ID``.

    Parameters
    ----------
    tree : VesselTree
    labels : dict of int to str, optional

    Returns
    -------
    dict of int to str
        Last edge id of each named branch -> name.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.views import branch_labels
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [1, 0, 2], [-1, 0, 2]],
    ...                      [1, 1, 1, 1], [-1, 0, 1, 1])
    >>> branch_labels(tree, {2: "left", 3: "right"})
    {2: 'left', 3: 'right'}
    """
    red = tree.reduced
    out: dict = {}

    def put(edge, name):
        edge = int(edge)
        if not 0 <= edge < tree.n_nodes or tree.parents[edge] < 0:
            raise ValueError(f"branch label for edge {edge}: no such edge "
                             f"(the tree has edges 1..{tree.n_nodes - 1} by child node id)")
        i = int(red.edge_of[edge])
        last = int(red.chains[i][-1])
        name = str(name).strip()
        if name and last not in out:
            out[last] = name

    for edge, name in (labels or {}).items():
        put(edge, name)
    for key in _LABEL_KEYS:
        arr = tree.point_data.get(key)
        if arr is None:
            continue
        arr = np.asarray(arr)
        if arr.dtype.kind not in "USO":
            continue
        for i in range(1, red.n_nodes):
            chain = red.chains[i]
            names = [str(arr[e]) for e in chain[::-1] if arr[e] is not None
                     and str(arr[e]).strip() not in ("", "None", "nan")]
            if names:
                put(chain[-1], names[0])
    src = getattr(tree, "source", None)
    if src and str(src).lower().endswith(".swc") and Path(str(src)).is_file():
        ids = tree.point_data.get("swc_id")
        if ids is not None:
            index = {int(v): k for k, v in enumerate(np.asarray(ids))}
        else:  # SWC ids 1..N in file order
            index = {int(v) + 1: k for k, v in enumerate(np.asarray(tree.original_ids))}
        with open(src, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if not line.lstrip().startswith("#"):
                    continue
                m = _SWC_LABEL.match(line)
                if not m:
                    continue
                sid = int(m.group(1))
                node = index.get(sid)
                if node is not None and 0 <= node < tree.n_nodes and tree.parents[node] >= 0:
                    put(node, m.group(2))
    return out


# ---------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------
def _size2(size):
    if np.isscalar(size):
        return (int(size), int(size))
    w, h = (int(v) for v in size)
    if w < 16 or h < 16:
        raise ValueError(f"size must be at least 16 x 16 pixels, got {w} x {h}")
    return (w, h)


def _as_mesh(obj, what):
    import pyvista as pv

    if isinstance(obj, (str, os.PathLike)):
        if not Path(obj).is_file():
            raise FileNotFoundError(f"{obj}: no such {what} file")
        return pv.read(os.fspath(obj))
    return pv.wrap(obj)


def _diverging(values):
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return bool(v.size and v.min() < 0.0 < v.max())


def _rgba_of(color):
    from matplotlib.colors import to_rgb

    return np.asarray(to_rgb(color), float)


def _dilate(mask, r):
    """Binary dilation by a (2r+1)^2 square (outside the image counts as empty)."""
    from scipy import ndimage

    return ndimage.binary_dilation(mask, structure=np.ones((2 * r + 1, 2 * r + 1), bool))


def _min_filter(values, mask, r):
    """Per pixel, the minimum of ``values`` over the ``mask`` pixels in a (2r+1)^2 square
    (inf where none)."""
    from scipy import ndimage

    return ndimage.minimum_filter(np.where(mask, values, np.inf), size=2 * r + 1,
                                  mode="constant", cval=np.inf)


def _pack_depth(d, show):
    """Depth in [0, 1] packed into 24 bits of RGB, ``show`` as alpha (the quad's shader
    unpacks it into ``gl_FragDepth``)."""
    q = np.rint(np.clip(d, 0.0, 1.0) * 16777215.0).astype(np.uint32)
    packed = np.empty(d.shape + (4,), np.uint8)
    packed[..., 0] = q >> 16
    packed[..., 1] = (q >> 8) & 255
    packed[..., 2] = q & 255
    packed[..., 3] = np.where(show, 255, 0)
    return packed


def _texture(width, height):
    """A pyvista ImageData with a uchar4 point array and a nearest-neighbour vtkTexture."""
    import pyvista as pv
    from vtkmodules.vtkRenderingCore import vtkTexture

    img = pv.ImageData(dimensions=(width, height, 1))
    img.point_data["v"] = np.zeros((width * height, 4), np.uint8)
    tex = vtkTexture()
    tex.SetInputData(img)
    tex.InterpolateOff()
    tex.RepeatOff()
    tex.EdgeClampOn()
    tex.SetColorModeToDirectScalars()
    return img, tex


_QUAD_VS = "gl_Position = vec4(vertexMC.xy, 0.0, 1.0);\n"
# the traced colour, and the traced z-buffer depth packed in 24 bits (rgb) with the vessel
# mask in alpha; background pixels are discarded (depth stays at the far plane)
_QUAD_FS = """
  vec4 vvColour = texture(vvcolor, tcoordVCVSOutput);
  vec4 vvDepth = texture(vvdepth, tcoordVCVSOutput);
  if (vvDepth.a < 0.5) { discard; }
  gl_FragData[0] = vec4(vvColour.rgb, 1.0);
  gl_FragDepth = dot(floor(vvDepth.rgb * 255.0 + 0.5), vec3(65536.0, 256.0, 1.0)) / 16777215.0;
"""


# ---------------------------------------------------------------------------------------
# LinkedViews
# ---------------------------------------------------------------------------------------
class LinkedViews:
    """The linked 2D graph + 3D window: pick in one view, see it in both.

    One ``pyvista.Plotter`` with shape (1, 2): ``plotter.renderers[0]`` is the 3D view (the
    traced frame of :class:`~vesselvtk.render.frame.FramePipeline`, its depth written into
    the z-buffer so that meshes added to that renderer composite by depth),
    ``plotter.renderers[1]`` the 2D graph of :func:`~vesselvtk.layout.layout_tree` (line
    width by radius) over its pull-push background
    (:func:`~vesselvtk.render.background.layout_background`). Lichtenberg et al., VCBM 2019,
    sections 3.1 and 5, Figs. 2, 10 and 12.

    Interaction (the window's interactor): left drag rotates the 3D view and pans the 2D
    view, the wheel zooms, a left click selects the branch under the cursor in both views
    (:meth:`pick`, :meth:`select`), hovering shows the branch's numbers in a text box, and
    the keys ``p`` (pattern: none, stipple, hatch, grid), ``l`` (linear / radial layout),
    ``c`` (colour by layout, radius, Strahler order, each given scalar), ``r`` (reset the
    cameras) and ``s`` (screenshot) act as :meth:`key` describes. Camera changes re-trace
    the 3D frame; while events pile up only the last camera is traced.

    Parameters
    ----------
    tree : VesselTree
    size : (int, int), default: (1024, 512)
        Window size; each view gets half the width.
    mode : {"radial", "linear"}, default: "radial"
        Layout mode of the 2D graph.
    color_by : str, default: "layout"
        ``"layout"`` (the layout's HSV colours, categorical: which sub-tree), ``"radius"``,
        ``"strahler"``, or the name of one of ``scalars`` (or ``"surface"`` / ``"path"``,
        the wall distances to ``tumours`` / ``path``, computed when those are given).
        Scalars go through one colormap in both views with one scalar bar: ``cmap`` or a
        perceptually uniform map (viridis), a diverging one (RdBu_r, symmetric limits) for
        signed values.
    scalars : dict of str to (N,) array_like, optional
        Per-edge values (row ``e`` = edge ``parents[e] -> e``), shown on hover and
        available to ``color_by`` and ``pattern_where``.
    pattern : {"stipple", "hatch", "grid"}, optional
        Pattern drawn where ``pattern_where`` holds; default "stipple" when
        ``pattern_where`` is given, none otherwise.
    pattern_where : str, (N,) bool array_like or callable, optional
        Where the pattern is drawn, in both views: on the vessels in 3D, on the graph lines
        in 2D and on the 2D background next to those lines. A condition ``"NAME<VALUE"``
        (``<``, ``>``, ``<=``, ``>=``) on one of ``scalars``, ``radius``, ``strahler``,
        ``surface`` or ``path`` (see :func:`vesselvtk.render.selection.edge_selection`),
        a per-edge mask, or ``f(edge_ids) -> mask``. For ``surface`` and ``path`` the 2D
        background uses the distance of each pixel's 3D position (seed Fig. 2, right;
        Fig. 10).
    tumours : sequence of meshes or file names, optional
        Drawn translucent in the 3D view; the wall distance to the nearest is the scalar
        ``"surface"``.
    path : polyline mesh or file name, optional
        The access path: drawn as a tube in the 3D view; the wall distance to it is the
        scalar ``"path"``.
    organ : mesh or file name, optional
        Drawn very translucent in the 3D view.
    off_screen : bool, optional
        Default: pyvista's ``OFF_SCREEN``, and True where no window can open
        (:func:`~vesselvtk.render.view3d.has_display`).
    labels : dict of int to str, optional
        Branch names (edge id -> name); see :func:`branch_labels` for names the tree
        carries itself.
    layout : TreeLayout, optional
        A ready layout (e.g. ``layout_tree(tree, weights="distance", ...)``, seed Fig. 12);
        default ``layout_tree(tree)``.
    sdf : SkeletonSDF, optional
        A ready distance volume of ``tree``; default one of ``resolution``.
    resolution : int, default: 128
    cmap : str, optional
    clim : (float, float), optional
        Colormap limits of the scalar colour code.
    path_radius : float, default: 1.0
        Needle radius of the access path (tube drawn and distance).
    camera : Camera or vtkCamera, optional
        Initial 3D camera; default the tree framed from the front, 20 degrees elevation.
    title : str, optional
        Text in the upper left corner of the 3D view.
    **frame_kw
        Passed to :class:`~vesselvtk.render.frame.FramePipeline` (``silhouette``,
        ``period``, ``lp``, ``device`` ...).

    Attributes
    ----------
    plotter : pyvista.Plotter
    tree, layout, sdf
    graph : pyvista.PolyData
        The 2D graph: one line cell per tree edge, cell data ``segment`` (edge id),
        ``rgb`` (the colour in both views) and ``selected`` (uint8, 1 on the selected edges).
    scalars : dict of str to (N,) ndarray
    where : (N,) bool ndarray
        The per-edge ``pattern_where``.
    pattern, mode, color_by : the current settings (the keys change them)
    frames : int
        Number of traced 3D frames.
    timings : dict
        Milliseconds of the last trace (``trace``) and of the last composite into the
        window's textures (``composite``).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> tree = vv.samples.liver_tree(n_edges=200)                     # doctest: +SKIP
    >>> lv = vv.LinkedViews(tree, size=(512, 256), off_screen=True)   # doctest: +SKIP
    >>> lv.render()                                                   # doctest: +SKIP
    >>> edge = lv.pick(128, 128); lv.select(edge)                     # doctest: +SKIP
    >>> lv.graph.cell_data["selected"].sum() == len(lv.selected)      # doctest: +SKIP
    True
    >>> lv.screenshot("linked.png"); lv.close()                       # doctest: +SKIP
    """

    #: How far (window pixels) the 2D background pattern reaches from the graph lines.
    BAND = 24.0

    def __init__(self, tree, *, size=(1024, 512), mode="radial", color_by="layout",
                 scalars=None, pattern=None, pattern_where=None, tumours=(), path=None,
                 organ=None, off_screen=None, labels=None, layout=None, sdf=None,
                 resolution=128, cmap=None, clim=None, path_radius=1.0, camera=None,
                 title=None, point=None, **frame_kw):
        import pyvista as pv

        size = _size2(size)
        if mode not in ("linear", "radial"):
            raise ValueError(f"mode must be 'linear' or 'radial', got {mode!r}")
        if pattern is not None and pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {pattern!r}")
        n = tree.n_nodes
        if n < 2:
            raise ValueError(f"LinkedViews needs a tree with at least one edge, got {n} node(s)")
        self.tree = tree
        self.n_edges = n  # length of the per-edge tables (row 0 / the root is no edge)
        self.tumours = [_as_mesh(t, "tumour") for t in (tumours or ())]
        self.path = None if path is None else _as_mesh(path, "path")
        self.organ = None if organ is None else _as_mesh(organ, "organ")
        self.path_radius = float(path_radius)
        self.scalars = {}
        for name, values in (scalars or {}).items():
            v = np.asarray(values, float).reshape(-1)
            if v.shape != (n,):
                raise ValueError(f"scalars[{name!r}] has {v.size} values; the tree has {n} "
                                 f"nodes (one value per edge id = child node id)")
            self.scalars[str(name)] = v
        if self.tumours and "surface" not in self.scalars:
            self.scalars["surface"] = np.min([surface_distance(tree, t)
                                              for t in self.tumours], axis=0)
        self.point = None if point is None else np.asarray(point, float).reshape(3)
        if self.point is not None and "distance" not in self.scalars:
            from .render.selection import edge_values

            self.scalars["distance"] = edge_values(tree, "distance", self.point)
        if self.path is not None and "path" not in self.scalars:
            self.scalars["path"] = path_distance(tree, self.path, self.path_radius)
        self.cmap, self.clim = cmap, clim
        self._color_cycle = ["layout", "radius", "strahler", *self.scalars]
        if color_by not in self._color_cycle:
            raise ValueError(f"color_by must be one of {self._color_cycle}, got {color_by!r}")
        self.color_by = color_by
        self.where_text = pattern_where if isinstance(pattern_where, str) else None
        self.where = self._where(pattern_where)
        if pattern is None and pattern_where is not None:
            pattern = "stipple"
        self.pattern = pattern
        self.mode = mode
        self.layout = layout if layout is not None else layout_tree(tree)
        if self.layout.tree is not tree and self.layout.tree.n_nodes != n:
            raise ValueError("layout was made for another tree "
                             f"({self.layout.tree.n_nodes} nodes, this tree {n})")
        if sdf is None:
            from .sdf import SkeletonSDF

            sdf = SkeletonSDF(tree, resolution=int(resolution),
                              device=frame_kw.pop("device", None))
        self.sdf = sdf
        self.labels = branch_labels(tree, labels)
        self.title = title
        self._frame_kw = frame_kw
        red = tree.reduced
        self._edge_of = red.edge_of
        self._chains = red.chains
        self._branches = tree.branch_table()
        self._strahler = np.asarray(tree.strahler)
        edges = tree.edges
        r = np.asarray(tree.radii, float)
        self._edge_radius = np.zeros(n)
        self._edge_radius[tree.edge_ids] = 0.5 * (r[edges[:, 0]] + r[edges[:, 1]])
        self._selected = np.zeros(0, np.int64)
        self.frames = 0
        self.timings = {}
        self.screenshots = 0
        self._hover_edge = None
        self._dirty = False
        self._iren = None
        self._style = None

        if off_screen is None:
            off_screen = bool(pv.OFF_SCREEN) or not has_display()
        self.off_screen = bool(off_screen)
        self.plotter = pv.Plotter(shape=(1, 2), window_size=size, off_screen=self.off_screen,
                                  border=False)
        pl = self.plotter
        pl.render_window.SetMultiSamples(0)  # z at pixel centres, as the tracer
        self._ren3d, self._ren2d = pl.renderers[0], pl.renderers[1]
        self._ren3d.set_background("white")
        self._ren2d.set_background("white")
        self._fp = None
        self._state = None
        self._setup_3d(camera)
        self._setup_2d()
        self._apply_colors()
        self._obs = self._ren3d.AddObserver("StartEvent", self._on_start_3d)
        self._setup_interaction()

    # -- per-edge tables -------------------------------------------------------------------
    def _where(self, where):
        n = self.n_edges
        if where is None:
            return np.zeros(n, bool)
        if isinstance(where, str):
            name, op, value = parse_where(where)
            if name in self.scalars:
                v = self.scalars[name]
                sel = {"<": v < value, ">": v > value, "<=": v <= value,
                       ">=": v >= value}[op]
            else:
                sel = edge_selection(self.tree, where, surfaces=self.tumours, path=self.path,
                                     path_radius=self.path_radius)
        elif callable(where):
            sel = np.asarray(where(np.arange(n)), bool).reshape(-1)
        else:
            sel = np.asarray(where, bool).reshape(-1)
        if sel.shape != (n,):
            raise ValueError(f"pattern_where must give one value per edge id ({n}), "
                             f"got shape {sel.shape}")
        sel = sel.copy()
        sel[np.asarray(self.tree.parents) < 0] = False
        return sel

    def color_values(self):
        """The per-edge scalar of the current colour code (None for ``"layout"``)."""
        if self.color_by == "layout":
            return None
        if self.color_by == "radius":
            return self._edge_radius
        if self.color_by == "strahler":
            return self._strahler.astype(float)
        return self.scalars[self.color_by]

    def _color_map(self):
        """(cmap name, (lo, hi)) of the current scalar colour code."""
        v = self.color_values()
        vals = v[np.asarray(self.tree.parents) >= 0]
        vals = vals[np.isfinite(vals)]
        lo, hi = (float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0)
        if self.clim is not None and self.color_by in self.scalars:
            lo, hi = (float(c) for c in self.clim)
        signed = lo < 0.0 < hi
        if signed:
            m = max(abs(lo), abs(hi))
            lo, hi = -m, m
        # distances: the nearest (the riskiest) brightest
        default = "viridis_r" if self.color_by in ("surface", "path", "distance") else "viridis"
        cmap = self.cmap or ("RdBu_r" if signed else default)
        if hi <= lo:
            hi = lo + 1.0
        return cmap, (lo, hi)

    def edge_rgb(self):
        """(N, 3) RGB in [0, 1] per edge id of the current colour code (both views)."""
        if self.color_by == "layout":
            return np.nan_to_num(np.asarray(self.layout.edge_colors(), float), nan=0.6)
        cmap, clim = self._color_map()
        return colormap_colors(self.color_values(), cmap, clim=clim)

    # -- 3D view ---------------------------------------------------------------------------
    def _setup_3d(self, camera):
        import pyvista as pv
        from vtkmodules.vtkRenderingCore import vtkActor
        from vtkmodules.vtkRenderingOpenGL2 import vtkOpenGLPolyDataMapper

        pl, ren = self.plotter, self._ren3d
        w, h = self._view_size(ren)
        self._tex_color_img, self._tex_color = _texture(w, h)
        self._tex_depth_img, self._tex_depth = _texture(w, h)
        quad = pv.Plane(center=(0, 0, 0), direction=(0, 0, 1), i_size=2, j_size=2,
                        i_resolution=1, j_resolution=1)
        mapper = vtkOpenGLPolyDataMapper()
        mapper.SetInputData(quad)
        actor = vtkActor()
        actor.SetMapper(mapper)
        actor.GetProperty().SetTexture("vvcolor", self._tex_color)
        actor.GetProperty().SetTexture("vvdepth", self._tex_depth)
        actor.GetProperty().LightingOff()
        actor.UseBoundsOff()
        actor.PickableOff()
        sp = actor.GetShaderProperty()
        sp.AddVertexShaderReplacement("//VTK::PositionVC::Impl", True, _QUAD_VS, False)
        sp.AddFragmentShaderReplacement("//VTK::Light::Impl", False, _QUAD_FS, False)
        sp.AddFragmentShaderReplacement("//VTK::TCoord::Impl", True, "", False)
        ren.AddActor(actor)
        # the quad is placed in clip space by its shader: VTK's frustum culler, which reads
        # its model bounds (a 2-unit square at the origin), dropped it whenever the origin
        # was out of view (a tree away from the origin drew nothing)
        ren.GetCullers().RemoveAllItems()
        self.trace_actor = actor
        self._bounds = np.asarray(self.tree.surface_bounds, float)
        pl.subplot(0, 0)
        for k, t in enumerate(self.tumours):
            pl.add_mesh(t, color="#b22222" if k == 0 else "#e9967a", opacity=0.55,
                        smooth_shading=True, name=f"tumour_{k}", reset_camera=False,
                        pickable=False)
        if self.path is not None:
            tube = self.path.tube(radius=max(self.path_radius, 1e-3), n_sides=16)
            pl.add_mesh(tube, color="#1a9641", smooth_shading=True, name="access_path",
                        reset_camera=False, pickable=False)
        if self.organ is not None:
            pl.add_mesh(self.organ, color="#c8a080", opacity=0.12, smooth_shading=True,
                        name="organ", reset_camera=False, pickable=False)
        if self.title:
            pl.add_text(str(self.title), position="upper_left", font_size=10, color="black",
                        name="title")
        self._set_camera_3d(camera)

    def _set_camera_3d(self, camera=None):
        w, h = self._view_size(self._ren3d)
        if camera is None:
            camera = default_camera(self._bounds, (w, h), elevation=20.0)
        elif not isinstance(camera, Camera):
            camera = Camera.from_vtk(camera, (w, h))
        camera.to_vtk(self._ren3d.GetActiveCamera(), clipping=False)
        self._ren3d.camera_set = True
        self._initial_camera = camera

    @staticmethod
    def _view_size(ren):
        """Pixel size of a renderer's viewport (from the window size and the viewport)."""
        win = ren.GetRenderWindow()
        W, H = (int(v) for v in win.GetSize())
        x0, y0, x1, y1 = ren.GetViewport()
        return (max(int(round(x1 * W)) - int(round(x0 * W)), 1),
                max(int(round(y1 * H)) - int(round(y0 * H)), 1))

    @staticmethod
    def _view_origin(ren):
        win = ren.GetRenderWindow()
        W, H = (int(v) for v in win.GetSize())
        x0, y0, _, _ = ren.GetViewport()
        return int(round(x0 * W)), int(round(y0 * H))

    def _scene_bounds(self):
        b = self._bounds.copy()
        vb = np.asarray(self._ren3d.ComputeVisiblePropBounds(), float)
        if np.all(np.isfinite(vb)) and vb[1] >= vb[0]:
            b[0::2] = np.minimum(b[0::2], vb[0::2])
            b[1::2] = np.maximum(b[1::2], vb[1::2])
        return b

    def _camera_state(self):
        c = self._ren3d.GetActiveCamera()
        return (self._view_size(self._ren3d), c.GetPosition(), c.GetFocalPoint(),
                c.GetViewUp(), c.GetViewAngle(), c.GetParallelProjection(),
                c.GetParallelScale(), c.GetClippingRange())

    def _on_start_3d(self, *_):
        self._ren3d.ResetCameraClippingRange(*self._scene_bounds())
        if self._camera_state() != self._state:
            self._trace()

    def _pipeline(self, size):
        if self._fp is None or self._fp.size != size:
            kw = dict(self._frame_kw)
            self._fp = None   # the old size's buffers go before the new ones are made
            self._fp = FramePipeline(self.sdf, size=size, pattern=self.pattern,
                                     pattern_where=self.where, colors=self._rgb, **kw)
            self._tex_color_img.dimensions = (size[0], size[1], 1)
            self._tex_depth_img.dimensions = (size[0], size[1], 1)
            self._tex_color_img.point_data["v"] = np.zeros((size[0] * size[1], 4), np.uint8)
            self._tex_depth_img.point_data["v"] = np.zeros((size[0] * size[1], 4), np.uint8)
        return self._fp

    def _trace(self):
        """Trace, shade and pattern one frame for the 3D renderer's camera (S3-S5)."""
        t0 = time.perf_counter()
        size = self._view_size(self._ren3d)
        fp = self._pipeline(size)
        cam = Camera.from_vtk(self._ren3d.GetActiveCamera(), size)
        w, h = size
        fp.render(cam, readback=False)
        # the quad's two textures and the picking arrays, made on the device (the depth is
        # S4's pull-push fill off the vessels: silhouettes drawn on missed rays take the
        # depth of the vessel they outline)
        tex = fp.composite_textures()
        self._seg, self._depth = tex["segment"], tex["depth"]
        self._base_tex = (tex["color"], tex["packed"])
        self.camera = cam
        self._state = self._camera_state()
        self.frames += 1
        self.timings["trace"] = 1e3 * (time.perf_counter() - t0)
        self._composite()

    def _composite(self):
        """Selection overlay on the last traced frame, into the quad's two textures.

        The frame's own textures (colour, and the depth packed into RGB with the shown mask
        as alpha: :meth:`FramePipeline.composite_textures`) are kept; a selection copies
        them and redraws only the selection's bounding box (a click costs a box, not a
        frame)."""
        t0 = time.perf_counter()
        seg, depth = self._seg, self._depth
        col, packed = self._base_tex
        sel = None
        if self._selected.size:
            lut = np.zeros(self.n_edges + 1, bool)
            lut[self._selected + 1] = True
            sel = lut[seg + 1]
            jj, ii = np.nonzero(sel)
            if not jj.size:
                sel = None
        if sel is not None:  # the highlight and its outline, on the bounding box only
            h, w = sel.shape
            box = (slice(max(jj.min() - 3, 0), min(jj.max() + 4, h)),
                   slice(max(ii.min() - 3, 0), min(ii.max() + 4, w)))
            col, packed = col.copy(), packed.copy()
            hi = np.asarray(HIGHLIGHT) * 255.0
            sb = sel[box]
            rgb = col[box][..., :3]
            rgb[sb] = np.clip(0.45 * rgb[sb] + 0.55 * (0.5 * hi + 127.5), 0, 255)
            ring = _dilate(sb, 2) & ~sb
            db64 = depth[box].astype(np.float64)
            near = _min_filter(db64, sb, 2)
            rgb[ring] = hi
            show0 = packed[box][..., 3] > 0
            d0 = np.where(show0, np.minimum(db64, 1.0 - 1e-7), 1.0)
            db = np.where(ring, np.minimum(near, d0) - 1e-6, d0)
            packed[box] = _pack_depth(db, show0 | ring)
        self._tex_color_img.point_data["v"] = col.reshape(-1, 4)
        self._tex_depth_img.point_data["v"] = packed.reshape(-1, 4)
        self._tex_color_img.Modified()
        self._tex_depth_img.Modified()
        self.timings["composite"] = 1e3 * (time.perf_counter() - t0)

    # -- 2D view ---------------------------------------------------------------------------
    def _setup_2d(self):
        from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor
        from vtkmodules.vtkRenderingCore import vtkTextActor

        ren = self._ren2d
        self._actors2d = {}
        self._bar = vtkScalarBarActor()
        self._bar.SetNumberOfLabels(5)
        self._bar.SetOrientationToHorizontal()
        self._bar.SetTextPositionToPrecedeScalarBar()
        self._bar.SetVerticalTitleSeparation(4)
        self._bar.SetPosition(0.12, 0.02)
        self._bar.SetWidth(0.76)
        self._bar.SetHeight(0.085)
        for prop in (self._bar.GetTitleTextProperty(), self._bar.GetLabelTextProperty()):
            prop.SetColor(0.1, 0.1, 0.1)
            prop.ShadowOff()
            prop.ItalicOff()
            prop.BoldOff()
            prop.SetFontSize(12)
        self._bar.UnconstrainedFontSizeOn()
        self._bar.VisibilityOff()
        ren.AddViewProp(self._bar)
        self._bar_title = vtkTextActor()
        btp = self._bar_title.GetTextProperty()
        btp.SetFontSize(13)
        btp.SetColor(0.1, 0.1, 0.1)
        btp.SetJustificationToCentered()
        self._bar_title.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
        self._bar_title.SetPosition(0.5, 0.14)
        self._bar_title.VisibilityOff()
        ren.AddViewProp(self._bar_title)
        self._hover = vtkTextActor()
        tp = self._hover.GetTextProperty()
        tp.SetFontSize(13)
        tp.SetColor(0.05, 0.05, 0.05)
        tp.SetBackgroundColor(1.0, 1.0, 0.92)
        tp.SetBackgroundOpacity(0.9)
        tp.SetFrame(True)
        tp.SetFrameColor(0.4, 0.4, 0.4)
        tp.SetFontFamilyToCourier()
        tp.SetVerticalJustificationToTop()
        self._hover.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
        self._hover.SetPosition(0.015, 0.985)
        self._hover.VisibilityOff()
        ren.AddViewProp(self._hover)
        self._build_graph()

    def _build_graph(self):
        """The 2D graph, its background image and the 2D camera for the current mode."""
        import pyvista as pv

        w, h = self._view_size(self._ren2d)
        # the trunk (root to its first branching) drawn in radial mode too, where the seed's
        # mapping puts both its ends at the centre: visible, pickable, selectable
        self.graph = self.layout.to_polydata(self.mode, root_length=DEFAULT_ROOT_LENGTH)
        g = self.graph
        g.cell_data["selected"] = np.zeros(g.n_cells, np.uint8)
        seg = np.asarray(g.cell_data["segment"], np.int64)
        self._graph_seg = seg
        self._graph_lines = np.asarray(g.lines).reshape(-1, 3)[:, 1:]
        # background: a 3D position per pixel (pull-push, seed section 3.4) at half size
        bw, bh = max(w // 2, 16), max(h // 2, 16)
        pos, mask, T = layout_background(self.layout, (bw, bh), self.mode,
                                         root_length=DEFAULT_ROOT_LENGTH)
        self._bg_pos, self._bg_mask, self._bg_T = pos, mask, T
        s = T[0, 0]
        lo = (np.array([-0.5, -0.5]) - T[:2, 2]) / s
        hi = (np.array([bw - 0.5, bh - 0.5]) - T[:2, 2]) / s
        self._bg_lo, self._bg_hi = lo, hi
        self._px_full = s * w / bw  # window pixels per layout unit, the graph filling the view
        self._bg_nearest = None
        self._bg_surface = self._bg_path = None
        plane = pv.Plane(center=(*(0.5 * (lo + hi)), -0.02), direction=(0, 0, 1),
                         i_size=hi[0] - lo[0], j_size=hi[1] - lo[1], i_resolution=1,
                         j_resolution=1)
        img, tex = _texture(bw, bh)
        tex.InterpolateOn()
        self._bg_img, self._bg_tex = img, tex
        self._replace_2d("background", plane, texture=tex)
        self._reset_camera_2d()

    def _bar_strip(self):
        if self.color_by == "layout":
            return 0.0
        _, h = self._view_size(self._ren2d)  # the title's font has a fixed pixel size
        return min(max(BAR_STRIP, (self._bar_title.GetPosition()[1] * h + 20.0) / max(h, 1)), 0.4)

    def _reset_camera_2d(self):
        """The whole graph in view, above the scalar bar's strip when the bar is shown."""
        lo, hi = self._bg_lo, self._bg_hi
        self._strip = m = self._bar_strip()
        self._px_per_unit = self._px_full * (1.0 - m)  # at the reset zoom
        half = 0.5 * (hi[1] - lo[1]) / (1.0 - m)
        c = self._ren2d.GetActiveCamera()
        cx, cy = 0.5 * (lo[0] + hi[0]), hi[1] - half
        c.SetFocalPoint(cx, cy, 0.0)
        c.SetPosition(cx, cy, 10.0)
        c.SetViewUp(0.0, 1.0, 0.0)
        c.ParallelProjectionOn()
        c.SetParallelScale(half)
        c.SetClippingRange(1.0, 20.0)
        self._ren2d.camera_set = True

    def _replace_2d(self, name, mesh, *, texture=None, **kw):
        import pyvista as pv

        old = self._actors2d.pop(name, None)
        if old is not None:
            self._ren2d.RemoveActor(old)
        if mesh is None or mesh.n_points == 0:
            return None
        mapper = pv.DataSetMapper(mesh)
        from vtkmodules.vtkRenderingCore import vtkActor

        actor = vtkActor()
        actor.SetMapper(mapper)
        prop = actor.GetProperty()
        prop.LightingOff()
        if texture is not None:
            actor.SetTexture(texture)
            mapper.ScalarVisibilityOff()
        if kw.get("rgb"):
            mapper.SetScalarModeToUseCellFieldData()
            mapper.SelectColorArray("rgb")
            mapper.SetColorModeToDirectScalars()
            mapper.ScalarVisibilityOn()
        else:
            mapper.ScalarVisibilityOff() if texture is None else None
            if "color" in kw:
                prop.SetColor(*_rgba_of(kw["color"]))
        if "line_width" in kw:
            prop.SetLineWidth(float(kw["line_width"]))
        if "point_size" in kw:
            prop.SetPointSize(float(kw["point_size"]))
            prop.SetRepresentationToPoints()
        actor.SetPickable(False)
        self._ren2d.AddActor(actor)
        self._actors2d[name] = actor
        return actor

    def _lines_2d(self):
        """Graph lines by width class (radius quartile), a dark outline below them, the
        selection highlight below that, and the pattern marks on top."""
        g = self.graph
        w, _ = self._view_size(self._ren2d)
        unit = max(w / 512.0, 0.75)
        r = self._edge_radius[self._graph_seg]
        cuts = np.quantile(r, [0.25, 0.5, 0.75]) if r.size else np.zeros(3)
        group = np.searchsorted(cuts, r, side="right")
        self._line_widths = unit * np.array([1.5, 2.5, 3.5, 5.0])[group]
        for k in range(4):
            ids = np.flatnonzero(group == k)
            part = g.extract_cells(ids) if ids.size else None
            under = None
            if part is not None:
                under = part.copy()
                under.points[:, 2] = -0.01
                part.points[:, 2] = 0.0
            width = unit * (1.5, 2.5, 3.5, 5.0)[k]
            self._replace_2d(f"outline_{k}", under, color="#303030", line_width=width + 2.0)
            self._replace_2d(f"lines_{k}", part, rgb=True, line_width=width)
        self._selection_2d()
        self._pattern_2d()
        self._labels_2d()

    def _selection_2d(self):
        g = self.graph
        sel = np.isin(self._graph_seg, self._selected)
        g.cell_data["selected"] = sel.astype(np.uint8)
        w, _ = self._view_size(self._ren2d)
        unit = max(w / 512.0, 0.75)
        part = None
        if sel.any():  # the selected lines as their own segments, just below the graph
            import pyvista as pv

            pts = np.asarray(g.points)[self._graph_lines[sel].reshape(-1)].copy()
            pts[:, 2] = -0.005
            k = int(sel.sum())
            part = pv.PolyData(pts, lines=np.hstack([np.full((k, 1), 2),
                                                     np.arange(2 * k).reshape(k, 2)]))
        old = self._actors2d.get("selection")
        if old is not None and part is not None:  # same look: a new input only
            old.GetMapper().SetInputData(part)
            old.GetProperty().SetLineWidth(unit * 5.0 + 6.0)
            return
        self._replace_2d("selection", part, color=HIGHLIGHT, line_width=unit * 5.0 + 6.0)

    def _pattern_2d(self):
        """Pattern marks on the flagged graph lines (dots for stipple, cross ticks for
        hatch, both for grid) at a fixed screen spacing, and the background."""
        import pyvista as pv

        marks = None
        if self.pattern is not None and self.where.any():
            pts = np.asarray(self.graph.points, float)[:, :2]
            flagged = np.flatnonzero(self.where[self._graph_seg])
            a = pts[self._graph_lines[flagged, 0]]
            b = pts[self._graph_lines[flagged, 1]]
            step = 7.0 / self._px_per_unit
            L = np.linalg.norm(b - a, axis=1)
            # marks at a constant arc-length step along each flagged line
            ns = np.floor(L / step).astype(int) + 1
            idx = np.repeat(np.arange(flagged.size), ns)
            start = np.concatenate([[0], np.cumsum(ns)[:-1]])
            k = np.arange(ns.sum()) - np.repeat(start, ns)
            t = ((k + 0.5) * step / np.maximum(L[idx], 1e-12)).clip(0, 1)
            p = a[idx] + t[:, None] * (b - a)[idx]
            if self.pattern == "stipple" or self.pattern == "grid":
                marks = pv.PolyData(np.column_stack([p, np.full(len(p), 0.01)]))
            if self.pattern in ("hatch", "grid"):
                d = (b - a)[idx] / np.maximum(L[idx], 1e-12)[:, None]
                nrm = np.column_stack([-d[:, 1], d[:, 0]]) * (4.0 / self._px_per_unit)
                p0 = np.column_stack([p - nrm, np.full(len(p), 0.01)])
                p1 = np.column_stack([p + nrm, np.full(len(p), 0.01)])
                m = len(p)
                ticks = pv.PolyData(np.vstack([p0, p1]),
                                    lines=np.column_stack([np.full(m, 2), np.arange(m),
                                                           np.arange(m) + m]).ravel())
                self._replace_2d("pattern_ticks", ticks, color="#202020", line_width=1.2)
            else:
                self._replace_2d("pattern_ticks", None)
        else:
            self._replace_2d("pattern_ticks", None)
        self._replace_2d("pattern_dots", marks, color="#202020", point_size=2.5)
        self._background_2d()

    def _background_field(self):
        """Per background pixel: the value of the colour scalar (or None) and whether the
        pattern condition holds there."""
        pos, lineless = self._bg_pos, ~self._bg_mask
        h, w = lineless.shape
        flat = pos.reshape(-1, 3)

        def spatial(name):
            if name == "surface" and self.tumours:
                from scipy.spatial import cKDTree

                if getattr(self, "_bg_surface", None) is None:
                    pts = np.vstack([np.asarray(t.points, float) for t in self.tumours])
                    self._bg_surface = cKDTree(pts).query(flat)[0].reshape(h, w)
                return self._bg_surface
            if name == "path" and self.path is not None:
                if getattr(self, "_bg_path", None) is None:
                    pp = np.asarray(self.path.points, float)
                    best = np.full(len(flat), np.inf)
                    for a, b in zip(pp[:-1], pp[1:]):
                        d = b - a
                        L2 = float(d @ d)
                        t = np.clip((flat - a) @ d / L2, 0, 1) if L2 > 0 else 0.0
                        best = np.minimum(best, np.linalg.norm(flat - a - np.outer(t, d)
                                                               if L2 > 0 else flat - a, axis=1))
                    self._bg_path = (best - self.path_radius).reshape(h, w)
                return self._bg_path
            if name == "distance" and self.point is not None:
                return np.linalg.norm(flat - self.point, axis=1).reshape(h, w)
            return None

        value = None
        if self.color_by in ("surface", "path", "distance"):
            value = spatial(self.color_by)
        flag = None
        if self.pattern is not None and self.where.any():
            if self.where_text is not None:
                name, op, thr = parse_where(self.where_text)
                v = spatial(name)
                if v is not None:
                    flag = {"<": v < thr, ">": v > thr, "<=": v <= thr, ">=": v >= thr}[op]
            if flag is None:  # the nearest line's condition
                near, _ = self._nearest_line()
                flag = self.where[near]
        if value is None and self.color_by != "layout":
            # a per-edge scalar: its values on the lines, filled by pull-push (smooth)
            from .render.pyramid import pull_push

            seg = self._bg_seg()
            on = seg >= 0
            v = np.where(on, self.color_values()[seg.clip(0)], 0.0)
            filled, _ = pull_push(v.astype(np.float32), on.astype(np.float32), k=1.0)
            value = np.where(on, v, np.asarray(filled, float))
        return value, flag

    def _bg_seg(self):
        if getattr(self, "_bg_seg_cache", None) is None or \
                self._bg_seg_cache[0] != self.mode:
            from .render.background import rasterize_layout

            h, w = self._bg_mask.shape
            self._bg_seg_cache = (self.mode, rasterize_layout(self.layout, (w, h),
                                                              self.mode)[1])
        return self._bg_seg_cache[1]

    def _nearest_line(self):
        if self._bg_nearest is None:
            from scipy.ndimage import distance_transform_edt

            seg = self._bg_seg()
            dist, (iy, ix) = distance_transform_edt(seg < 0, return_indices=True)
            self._bg_nearest = (seg[iy, ix].clip(0), dist)
        return self._bg_nearest

    def _background_2d(self):
        """Colour of the 2D background (a lightened colour code of each pixel's 3D
        position or nearest line), isolines, and the pattern where the condition holds."""
        h, w = self._bg_mask.shape
        value, flag = self._background_field()
        rgb = np.ones((h, w, 3))
        # the void space next to the lines (seed section 5): the colour code fades out and
        # the pattern stops BAND window pixels away from the nearest line
        _, dist = self._nearest_line()
        px = dist * self._view_size(self._ren2d)[0] / w  # in window pixels
        if value is not None:
            cmap, clim = self._color_map()
            col = colormap_colors(value.reshape(-1), cmap, clim=clim).reshape(h, w, 3)
            fade = (0.6 * np.exp(-px / 40.0))[..., None]
            rgb = fade * col + (1.0 - fade)
            # isolines of the colour scalar: 8 steps over the colour range
            lo, hi = clim
            q = np.floor((np.clip(value, lo, hi) - lo) / max(hi - lo, 1e-12) * 8.0)
            iso = np.zeros((h, w), bool)
            iso[:, 1:] |= q[:, 1:] != q[:, :-1]
            iso[1:, :] |= q[1:, :] != q[:-1, :]
            iso &= fade[..., 0] > 0.12
            rgb[iso] = 0.8 * rgb[iso]
        if flag is not None and flag.any():
            yy, xx = np.mgrid[0:h, 0:w]
            period = 5  # background pixels (half the window resolution)
            if self.pattern == "stipple":
                ink = ((xx % period) - 2) ** 2 + ((yy % period) - 2) ** 2 <= 1
            elif self.pattern == "hatch":
                ink = ((xx + yy) % period) == 0
            else:
                ink = ((xx % period) == 0) | ((yy % period) == 0)
            sel = flag & ink & (px <= self.BAND)
            rgb[sel] = 0.35 * rgb[sel]
        out = np.empty((h, w, 4), np.uint8)
        out[..., :3] = np.rint(np.clip(rgb, 0, 1) * 255)
        out[..., 3] = 255
        self._bg_img.point_data["v"] = out.reshape(-1, 4)
        self._bg_img.Modified()
        self.background_rgb = out[..., :3]

    def _labels_2d(self):
        from vtkmodules.vtkRenderingLabel import (vtkLabelPlacementMapper,
                                                  vtkPointSetToLabelHierarchy)
        from vtkmodules.vtkRenderingCore import vtkActor2D
        import pyvista as pv

        old = self._actors2d.pop("labels", None)
        if old is not None:
            self._ren2d.RemoveViewProp(old)
        if not self.labels:
            return
        pts = np.asarray(self.graph.points, float)
        names, where = [], []
        for last, name in self.labels.items():
            chain = self._chains[int(self._edge_of[last])]
            mid = chain[len(chain) // 2]
            a, b = pts[self.tree.parents[mid]], pts[mid]
            where.append(0.5 * (a + b) + [0, 0, 0.02])
            names.append(name)
        poly = pv.PolyData(np.asarray(where))
        from vtkmodules.vtkCommonCore import vtkStringArray

        arr = vtkStringArray()
        arr.SetName("name")
        for s in names:
            arr.InsertNextValue(s)
        poly.GetPointData().AddArray(arr)
        poly.point_data["priority"] = np.arange(len(names), 0, -1).astype(np.float64)
        hier = vtkPointSetToLabelHierarchy()
        hier.SetInputData(poly)
        hier.SetLabelArrayName("name")
        hier.SetPriorityArrayName("priority")
        tp = hier.GetTextProperty()
        tp.SetFontSize(12)
        tp.SetColor(0.05, 0.05, 0.05)
        tp.BoldOn()
        tp.ShadowOff()
        mapper = vtkLabelPlacementMapper()
        mapper.SetInputConnection(hier.GetOutputPort())
        mapper.SetShapeToRoundedRect()
        mapper.SetStyleToFilled()
        mapper.SetBackgroundColor(1.0, 1.0, 1.0)
        mapper.SetBackgroundOpacity(0.75)
        mapper.SetMargin(2)
        actor = vtkActor2D()
        actor.SetMapper(mapper)
        self._ren2d.AddViewProp(actor)
        self._actors2d["labels"] = actor

    def _update_bar(self):
        from vtkmodules.vtkCommonCore import vtkLookupTable
        import matplotlib

        if self.color_by == "layout":
            self._bar.VisibilityOff()
            self._bar_title.VisibilityOff()
            return
        cmap, (lo, hi) = self._color_map()
        lut = vtkLookupTable()
        lut.SetNumberOfTableValues(256)
        lut.SetRange(lo, hi)
        cm = matplotlib.colormaps[cmap]
        for i, c in enumerate(cm(np.linspace(0, 1, 256))):
            lut.SetTableValue(i, *c[:3], 1.0)
        lut.Build()
        self._bar.SetLookupTable(lut)
        # labels with the decimals their step needs ("0 15 30 45 60", "0.3 1.5 2.6 ..."),
        # not VTK's "%-#6.3g" ("143.", "0.00 15.0 30.0")
        step = (hi - lo) / 4.0
        decimals = 0 if self.color_by == "strahler" or not step > 0 else \
            int(min(3, max(0, 1 - math.floor(math.log10(step)))))
        self._bar.SetLabelFormat(f"%.{decimals}f")
        names = {"surface": "vessel wall to the nearest tumour",
                 "path": "vessel wall to the access path", "distance": "distance to the point",
                 "radius": "radius", "strahler": "Strahler order"}
        self._bar.SetTitle("")
        self._bar_title.SetInput(names.get(self.color_by, self.color_by))
        self._bar.VisibilityOn()
        self._bar_title.VisibilityOn()

    def _apply_colors(self):
        """Push the current colour code into both views."""
        self._rgb = self.edge_rgb()
        self.graph.cell_data["rgb"] = np.round(self._rgb[self._graph_seg] * 255).astype(np.uint8)
        if self._fp is not None:
            self._fp.set_colors(self._rgb)
            self._state = None  # re-trace
        if self._bar_strip() != self._strip:  # the scalar bar appears or goes
            self._reset_camera_2d()
        self._lines_2d()
        self._update_bar()

    def add_mesh(self, mesh, **kwargs):
        """Add a mesh to the 3D view (``pyvista.Plotter.add_mesh`` on ``renderers[0]``,
        without resetting the camera); it composites with the traced vessels by depth."""
        self.plotter.subplot(0, 0)
        kwargs.setdefault("reset_camera", False)
        actor = self.plotter.add_mesh(mesh, **kwargs)
        self._request_render()
        return actor

    # -- picking and selection -------------------------------------------------------------
    def view_at(self, x, y):
        """0 (3D view), 1 (2D view) or None for window pixel (x, y), VTK display
        coordinates (origin lower left)."""
        for k, ren in enumerate((self._ren3d, self._ren2d)):
            ox, oy = self._view_origin(ren)
            w, h = self._view_size(ren)
            if ox <= x < ox + w and oy <= y < oy + h:
                return k
        return None

    def pick(self, x, y):
        """The edge id under window pixel (x, y) (VTK display coordinates, origin lower
        left of the window), or None.

        In the 3D view: the traced G-buffer's ``segment`` at that pixel; in the 2D view: the
        nearest graph line within 3 px.

        Examples
        --------
        >>> lv.pick(100, 200)                                  # doctest: +SKIP
        417
        """
        x, y = float(x), float(y)
        view = self.view_at(x, y)
        if view is None:
            return None
        if view == 0:
            if self._state is None or getattr(self, "_seg", None) is None:
                self.render()
            ox, oy = self._view_origin(self._ren3d)
            i, j = int(x) - ox, int(y) - oy
            h, w = self._seg.shape
            if not (0 <= i < w and 0 <= j < h):
                return None
            e = int(self._seg[j, i])
            return e if e >= 0 else None
        return self._pick_2d(x, y)

    def graph_display_points(self):
        """(N, 2) window pixel coordinates of the 2D graph's points (through the 2D
        renderer's current camera)."""
        ren = self._ren2d
        w, h = self._view_size(ren)
        ox, oy = self._view_origin(ren)
        cam = ren.GetActiveCamera()
        m = cam.GetCompositeProjectionTransformMatrix(w / h, -1, 1)
        M = np.array([[m.GetElement(r, c) for c in range(4)] for r in range(4)])
        p = np.asarray(self.graph.points, float)
        clip = np.column_stack([p, np.ones(len(p))]) @ M.T
        ndc = clip[:, :2] / clip[:, 3:4]
        return np.column_stack([ox + (ndc[:, 0] + 1) * 0.5 * w, oy + (ndc[:, 1] + 1) * 0.5 * h])

    def _pick_2d(self, x, y):
        if not self._graph_seg.size:
            return None
        d2 = self.graph_display_points()
        # a window pixel (x, y) covers [x, x+1) x [y, y+1): its centre
        c = np.array([x + 0.5, y + 0.5]) if float(x).is_integer() else np.array([x, y])
        a, b = d2[self._graph_lines[:, 0]], d2[self._graph_lines[:, 1]]
        ab = b - a
        l2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        t = np.clip(np.einsum("ij,ij->i", c - a, ab) / l2, 0, 1)
        dist = np.linalg.norm(a + t[:, None] * ab - c, axis=1)
        k = int(np.argmin(dist))
        reach = PICK_RADIUS_2D + 0.5 * float(self._line_widths[k])
        return int(self._graph_seg[k]) if dist[k] <= reach else None

    def branch_of(self, edge):
        """Sorted edge ids of the branch (chain of T_r) holding ``edge``."""
        edge = int(edge)
        if not 0 <= edge < self.n_edges or self.tree.parents[edge] < 0:
            raise ValueError(f"edge {edge} is not an edge of the tree (edge ids are child "
                             f"node ids 1..{self.n_edges - 1} with a parent)")
        return np.sort(self._chains[int(self._edge_of[edge])])

    def select(self, edge_or_edges):
        """Select the branch of each given edge id (its whole T_r chain) in both views;
        ``None`` (or an empty list) clears the selection.

        Examples
        --------
        >>> lv.select(12); lv.selected                         # doctest: +SKIP
        array([10, 11, 12, 13])
        >>> lv.select(None); lv.selected.size                  # doctest: +SKIP
        0
        """
        if edge_or_edges is None:
            edges = []
        elif np.ndim(edge_or_edges) == 0:
            edges = [int(edge_or_edges)]
        else:
            edges = [int(e) for e in np.asarray(edge_or_edges).reshape(-1)]
        chains = [self.branch_of(e) for e in edges]
        sel = np.unique(np.concatenate(chains)) if chains else np.zeros(0, np.int64)
        self._selected = sel.astype(np.int64)
        self._selection_2d()
        if getattr(self, "_seg", None) is not None:
            self._composite()
        self._request_render()

    @property
    def selected(self):
        """Sorted edge ids of the selected branches (int64 array; empty for none)."""
        return self._selected.copy()

    def info(self, edge, units=None):
        """One text line about ``edge``'s branch: edge id, branch length, mean radius,
        Strahler order and each per-edge scalar (the hover text); ``units`` (e.g. ``"mm"``)
        after each length, radius and wall distance."""
        u = f" {units}" if units else ""
        edge = int(edge)
        i = int(self._edge_of[edge])
        b = i - 1
        tab = self._branches
        parts = [f"edge {edge}  branch {b}"]
        name = self.labels.get(int(self._chains[i][-1]))
        if name:
            parts[0] += f" ({name})"
        parts.append(f"length {tab['length'][b]:.1f}{u}  mean radius "
                     f"{tab['mean_radius'][b]:.2f}{u}  Strahler {int(tab['strahler'][b])}")
        names = {"surface": "wall to tumour", "path": "wall to path"}
        for k, v in self.scalars.items():
            parts.append(f"{names.get(k, k)} {float(v[edge]):.1f}"
                         f"{u if k in ('surface', 'path', 'distance') else ''}")
        return "\n".join(parts)

    def hover(self, x, y):
        """Update the hover text box for window pixel (x, y); returns its text ('' where
        no vessel is under the cursor)."""
        e = self.pick(x, y)
        if e == self._hover_edge:
            return self._hover.GetInput() or "" if e is not None else ""
        self._hover_edge = e
        if e is None:
            self._hover.VisibilityOff()
            text = ""
        else:
            text = self.info(e)
            self._hover.SetInput(text)
            self._hover.VisibilityOn()
        self._request_render()
        return text

    # -- keys --------------------------------------------------------------------------------
    def key(self, k):
        """Act on key ``k``: ``p`` next pattern (none, stipple, hatch, grid), ``l`` linear /
        radial, ``c`` next colour code, ``r`` reset the cameras, ``s`` screenshot
        (``vesselvtk_view_<n>.png`` in the working folder). Returns True if ``k`` is one of
        these keys."""
        if k == "p":
            i = PATTERNS.index(self.pattern)
            self.set_pattern(PATTERNS[(i + 1) % len(PATTERNS)])
        elif k == "l":
            self.set_mode("linear" if self.mode == "radial" else "radial")
        elif k == "c":
            i = self._color_cycle.index(self.color_by)
            self.set_color_by(self._color_cycle[(i + 1) % len(self._color_cycle)])
        elif k == "r":
            self.reset_cameras()
        elif k == "s":
            self.screenshots += 1
            path = f"vesselvtk_view_{self.screenshots}.png"
            self.screenshot(path)
            self.last_screenshot = path
        else:
            return False
        self._request_render()
        return True

    def set_pattern(self, pattern):
        """Pattern of both views: one of :data:`PATTERNS`."""
        if pattern not in PATTERNS:
            raise ValueError(f"pattern must be one of {PATTERNS}, got {pattern!r}")
        self.pattern = pattern
        if self._fp is not None:
            self._fp.pattern = pattern
            self._state = None
        self._pattern_2d()

    def set_pattern_where(self, where):
        """Where the pattern is drawn in both views (the class parameter
        ``pattern_where``: a condition such as ``"surface<15"``, a per-edge mask or a
        callable); ``None`` clears it. The pattern itself stays (:meth:`set_pattern`)."""
        sel = self._where(where)
        self.where_text = where if isinstance(where, str) else None
        self.where = sel
        if self._fp is not None:
            self._fp.set_pattern_where(sel)
            self._state = None
        self._pattern_2d()

    def set_mode(self, mode):
        """Layout mode of the 2D view: ``"linear"`` or ``"radial"``."""
        if mode not in ("linear", "radial"):
            raise ValueError(f"mode must be 'linear' or 'radial', got {mode!r}")
        self.mode = mode
        self._build_graph()
        self._apply_colors()

    def set_color_by(self, color_by):
        """Colour code of both views (see the class parameters)."""
        if color_by not in self._color_cycle:
            raise ValueError(f"color_by must be one of {self._color_cycle}, got {color_by!r}")
        self.color_by = color_by
        self._apply_colors()

    def reset_cameras(self):
        """Back to the initial 3D camera and the 2D view's full graph."""
        self._set_camera_3d(self._initial_camera)
        self._reset_camera_2d()

    # -- rendering and interaction -----------------------------------------------------------
    def render(self):
        """Render the window now (re-tracing the 3D view if its camera changed)."""
        if self.plotter.render_window is None:
            raise RuntimeError("the LinkedViews window is closed (show() closes it when it "
                               "returns, unless show(auto_close=False)): take screenshots "
                               "before, or make a new LinkedViews")
        self._dirty = False
        self._ensure_style()
        self.plotter.render_window.Render()

    def _request_render(self):
        if self._iren is not None and not self.off_screen and getattr(self, "_live", False):
            self._dirty = True  # the timer renders once, with the last camera
        else:
            self.render()

    def screenshot(self, filename=None):
        """Render and save the whole window as a PNG (or return the RGB array)."""
        self.render()
        if filename is None:
            return self.plotter.screenshot(return_img=True)
        self.plotter.screenshot(os.fspath(filename))
        return os.fspath(filename)

    @property
    def interactor(self):
        """The window's ``vtkRenderWindowInteractor`` (created for off-screen windows too,
        where it serves scripted events)."""
        return self._iren

    def _setup_interaction(self):
        from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera

        pl = self.plotter
        iren = getattr(getattr(pl, "iren", None), "interactor", None)
        if iren is None:
            from vtkmodules.vtkRenderingUI import vtkGenericRenderWindowInteractor

            iren = vtkGenericRenderWindowInteractor()
            iren.SetRenderWindow(pl.render_window)
        style = vtkInteractorStyleTrackballCamera()
        iren.SetInteractorStyle(style)
        self._iren, self._style = iren, style
        self._press = None
        style.AddObserver("LeftButtonPressEvent", self._on_left_press)
        style.AddObserver("LeftButtonReleaseEvent", self._on_left_release)
        style.AddObserver("MouseMoveEvent", self._on_move)
        style.AddObserver("MouseWheelForwardEvent", self._on_wheel)
        style.AddObserver("MouseWheelBackwardEvent", self._on_wheel)
        style.AddObserver("CharEvent", self._on_char)
        style.AddObserver("KeyPressEvent", lambda *a: None)
        self._live = False

    def _ensure_style(self):
        """pyvista's ``show`` installs its own interactor style: put ours back."""
        iren = getattr(getattr(self.plotter, "iren", None), "interactor", None)
        if iren is not None and iren is not self._iren:
            self._iren = iren
        if self._iren is not None and self._iren.GetInteractorStyle() is not self._style:
            self._iren.SetInteractorStyle(self._style)

    def _deferred(self, func):
        """Run a style handler with rendering off; the render happens once, later."""
        iren = self._iren
        if self._live:
            iren.EnableRenderOff()
            try:
                func()
            finally:
                iren.EnableRenderOn()
            self._dirty = True
        else:
            func()

    def _on_left_press(self, *_):
        x, y = self._iren.GetEventPosition()
        self._press = (x, y, self.view_at(x, y))
        st = self._style
        st.FindPokedRenderer(x, y)
        if self._press[2] == 1:
            st.OnMiddleButtonDown()  # the 2D view pans, it never rotates
        else:
            st.OnLeftButtonDown()

    def _on_left_release(self, *_):
        x, y = self._iren.GetEventPosition()
        press, self._press = self._press, None
        st = self._style
        if press is not None and press[2] == 1:
            st.OnMiddleButtonUp()
        else:
            st.OnLeftButtonUp()
        if press is not None and abs(press[0] - x) <= 2 and abs(press[1] - y) <= 2:
            self.select(self.pick(x, y))

    def _on_move(self, *_):
        x, y = self._iren.GetEventPosition()
        self._deferred(self._style.OnMouseMove)
        if self._press is None:
            self.hover(x, y)

    def _on_wheel(self, obj, event):
        st = self._style
        x, y = self._iren.GetEventPosition()
        st.FindPokedRenderer(x, y)
        func = st.OnMouseWheelForward if event == "MouseWheelForwardEvent" else \
            st.OnMouseWheelBackward
        self._deferred(func)

    def _on_char(self, *_):
        k = self._iren.GetKeyCode()
        if not self.key(k):
            if k in ("q", "e"):
                self._style.OnChar()  # exit as VTK does

    def _on_timer(self, *_):
        if self._dirty:
            self.render()

    def show(self, **kwargs):
        """Open the window and run its event loop until it is closed.

        While the window is open, mouse moves and wheel steps only move the cameras; a
        timer renders every 15 ms if something changed, so a slow trace never queues
        renders for cameras already left behind."""
        self._ensure_style()
        iren = self._iren
        self._live = not self.off_screen
        if self._live:
            # pyvista's show sets its own style once the window opens: ours again then
            self._style_obs = iren.AddObserver("StartEvent", lambda *a: self._ensure_style())
            iren.AddObserver("TimerEvent", self._on_timer)
            self._timer = iren.CreateRepeatingTimer(15)
        try:
            return self.plotter.show(**kwargs)
        finally:
            self._live = False

    def close(self):
        """Close the window and release the device buffers."""
        try:
            self._ren3d.RemoveObserver(self._obs)
        except Exception:  # pragma: no cover - already gone
            pass
        self._fp = None
        self.plotter.close()


# ---------------------------------------------------------------------------------------
# the 2D graph alone
# ---------------------------------------------------------------------------------------
def plot_layout(layout, filename=None, *, mode: str = "linear", size=(1024, 768),
                line_width: float = 3.0, width_by_radius: bool = False, outline: bool = True,
                off_screen: bool | None = None, title: str | None = None,
                background="white", root_length: float | None = None):
    """Draw the 2D graph of a :class:`~vesselvtk.layout.TreeLayout` with pyvista.

    The reduced edges are drawn as lines in the colours of the paper (HSV with hue = h,
    saturation = s, value = 1; Lichtenberg et al., VCBM 2019, section 3.1), seen from
    above with a parallel projection.

    Parameters
    ----------
    layout : TreeLayout
        From :func:`vesselvtk.layout_tree`.
    filename : str or os.PathLike, optional
        Where to save a PNG screenshot. Given, the plot is rendered off screen and the
        path is returned; otherwise the (not yet shown) ``pyvista.Plotter`` is returned.
    mode : {'linear', 'radial'}, default: 'linear'
        See :meth:`TreeLayout.to_polydata`.
    size : (int, int), default: (1024, 768)
        Window size in pixels.
    line_width : float, default: 3.0
        Line width in pixels (the widest lines with ``width_by_radius``).
    width_by_radius : bool, default: False
        Draw thicker vessels with thicker lines (four width classes by radius quartile,
        ``line_width / 4`` to ``line_width``).
    outline : bool, default: True
        Draw a thin dark outline under the lines, so that the pale colours of deep nodes
        (saturation near 0) stay visible on a white background.
    off_screen : bool, optional
        Default: True when ``filename`` is given.
    title : str, optional
        Text in the upper left corner.
    background : color, default: 'white'
    root_length : float, optional
        Passed to :meth:`TreeLayout.to_polydata`.

    Returns
    -------
    str or pyvista.Plotter
        The PNG's path, or the plotter when no ``filename`` was given.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.views import plot_layout
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 1], [1, 0, 2], [-1, 0, 2]],
    ...                      [1, 1, 1, 1], [-1, 0, 1, 1])
    >>> plot_layout(vv.layout_tree(tree), "layout.png", size=(200, 150))  # doctest: +SKIP
    'layout.png'
    """
    import pyvista as pv

    if layout.tree.n_edges == 0:
        raise TreeError("the tree has no edges: there is no graph to draw")
    if off_screen is None:
        off_screen = filename is not None or bool(pv.OFF_SCREEN)
    if filename is not None:
        off_screen = True
    poly = layout.to_polydata(mode, root_length=root_length)
    plotter = pv.Plotter(off_screen=off_screen, window_size=[int(v) for v in size])
    plotter.set_background(background)

    if poly.n_cells:
        if width_by_radius:
            # mean radius of each edge, in four quartile classes
            edges = layout.tree.edges
            r = 0.5 * (layout.tree.radii[edges[:, 0]] + layout.tree.radii[edges[:, 1]])
            cuts = np.quantile(r, [0.25, 0.5, 0.75])
            group = np.searchsorted(cuts, r, side="right")
            parts = [(poly.extract_cells(np.flatnonzero(group == g)), line_width * (g + 1) / 4.0)
                     for g in range(4) if np.any(group == g)]
        else:
            parts = [(poly, line_width)]
        for part, width in parts:
            if outline:
                # a dark copy slightly behind (the camera looks down -z), 2 px wider
                under = part.copy()
                under.points[:, 2] -= 1e-3
                plotter.add_mesh(under, color="#303030", line_width=width + 2.0, lighting=False)
            plotter.add_mesh(part, scalars="rgb", rgb=True, line_width=width,
                             lighting=False, show_scalar_bar=False)
    if title:
        plotter.add_text(str(title), position="upper_left", font_size=12, color="black")
    # pyvista wraps these methods in a decorator that mypy reads as unbound
    plotter.view_xy()  # type: ignore[call-arg]
    plotter.enable_parallel_projection()  # type: ignore[call-arg]
    plotter.reset_camera()  # type: ignore[call-arg]
    plotter.camera.zoom(0.95)
    if filename is None:
        return plotter
    path = os.fspath(filename)
    plotter.screenshot(path)
    plotter.close()
    return path


def linked_views_png(tree, filename, *, size=512, mode="radial", **kwargs):
    """Write one PNG of the linked window (:class:`LinkedViews`): the traced 3D view (left)
    beside the 2D graph (right), each ``size`` x ``size`` pixels.

    Parameters
    ----------
    tree : VesselTree
    filename : str or os.PathLike
    size : int, default: 512
        Height of the picture; each view is ``size`` x ``size`` pixels.
    mode : {'radial', 'linear'}, default: 'radial'
    **kwargs
        Passed to :class:`LinkedViews`.

    Returns
    -------
    str
        ``filename``.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.views import linked_views_png
    >>> tree = vv.samples.liver_tree(n_edges=200)                # doctest: +SKIP
    >>> linked_views_png(tree, "linked.png", size=256)           # doctest: +SKIP
    'linked.png'
    """
    size = int(size)
    lv = LinkedViews(tree, size=(2 * size, size), mode=mode, off_screen=True, **kwargs)
    try:
        return lv.screenshot(filename)
    finally:
        lv.close()
