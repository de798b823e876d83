"""3D view of the traced vessel surface: off-screen PNG rendering and an interactive
pyvista window that re-traces the exact surface whenever the camera moves.

The image is the hybrid exact sphere tracing of Lichtenberg et al. (VCBM 2019, section 3.2;
Hart 1996) shaded by :func:`vesselvtk.render.shading.shade` (section 5 effects).

Examples
--------
>>> import vesselvtk as vv
>>> from vesselvtk.render.view3d import render_png
>>> tree = vv.samples.liver_tree(n_edges=200)                        # doctest: +SKIP
>>> render_png(tree, "tree.png", size=512, silhouette=2)              # doctest: +SKIP
"""

from __future__ import annotations

import os
import sys

import numpy as np

from ..camera import Camera, as_camera, default_camera
from .shading import edge_colors, shade
from .trace import Tracer

__all__ = ["render_image", "render_png", "save_png", "TracedView", "show", "has_display"]


def _as_sdf(tree_or_sdf, resolution=128, device=None):
    from ..sdf import SkeletonSDF
    if isinstance(tree_or_sdf, SkeletonSDF):
        return tree_or_sdf
    return SkeletonSDF(tree_or_sdf, resolution=resolution, device=device)


def _size2(size):
    if np.isscalar(size):
        return (int(size), int(size))
    return (int(size[0]), int(size[1]))


def render_image(tree_or_sdf, *, size=512, camera=None, azimuth=0.0, elevation=0.0, zoom=1.0,
                 color_by="layout", silhouette=1.5, contours=False, depth_shadows=False,
                 resolution=128, device=None, **shade_kw) -> np.ndarray:
    """Trace and shade a tree (or a ready :class:`~vesselvtk.SkeletonSDF`) into an RGBA
    array ``(h, w, 4)`` uint8, row 0 at the top.

    Parameters are those of :func:`render_png`; ``camera`` (any camera :func:`trace`
    takes) overrides ``azimuth`` / ``elevation`` / ``zoom``.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.view3d import render_image
    >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> render_image(tree, size=32, resolution=32, color_by="radius").shape
    (32, 32, 4)
    """
    sdf = _as_sdf(tree_or_sdf, resolution, device)
    size = _size2(size)
    if camera is None:
        camera = default_camera(sdf.tree.surface_bounds, size, azimuth=azimuth,
                                elevation=elevation, zoom=zoom)
    tr = Tracer(sdf, size)
    tr.run(camera)
    colors = edge_colors(sdf.tree, color_by)
    return shade(tr.gbuffer(), colors, silhouette=silhouette, contours=contours,
                 depth_shadows=depth_shadows, **shade_kw)


def render_png(tree_or_sdf, filename, size=512, *, azimuth=0.0, elevation=0.0, zoom=1.0,
               color_by="layout", silhouette=1.5, contours=False, depth_shadows=False,
               resolution=128, device=None, background=(255, 255, 255, 255), **shade_kw):
    """Render the traced, shaded vessel surface off screen into a PNG file.

    Parameters
    ----------
    tree_or_sdf : VesselTree or SkeletonSDF
    filename : str or path
    size : int or (w, h), default 512
    azimuth, elevation, zoom : float
        Camera rotation about the focal point (degrees) after framing the tree from the
        front (-y, z up), and zoom factor.
    color_by : {"layout", "radius", "strahler"} or per-edge array, default "layout"
    silhouette : float, default 1.5
        Silhouette width in pixels (0: none). The outline is where a ray passed the
        surface within that width, so it also draws the vessels thinner than a pixel,
        which pixel-centre hits alone break into dashes.
    contours, depth_shadows : bool
        Inner contours and depth-dependent shadows (seed section 5).
    resolution : int, default 128
        SDF volume resolution when a tree is given.
    device : str, optional
        OpenCL device.
    background : 4 ints, default opaque white

    Returns
    -------
    str
        The file name.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.view3d import render_png
    >>> tree = vv.samples.liver_tree(n_edges=200)                      # doctest: +SKIP
    >>> render_png(tree, "liver.png", silhouette=2, depth_shadows=True)  # doctest: +SKIP
    'liver.png'
    """
    rgba = render_image(tree_or_sdf, size=size, azimuth=azimuth, elevation=elevation,
                        zoom=zoom, color_by=color_by, silhouette=silhouette, contours=contours,
                        depth_shadows=depth_shadows, resolution=resolution, device=device,
                        background=background, **shade_kw)
    return save_png(rgba, filename)


def save_png(rgba, filename) -> str:
    """Write an ``(H, W, 4)`` uint8 image (row 0 at the top, as numpy shows it) as a PNG
    with VTK's writer; returns the file name.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.render.view3d import save_png
    >>> save_png(np.zeros((4, 6, 4), np.uint8), "empty.png")     # doctest: +SKIP
    'empty.png'
    """
    import pyvista as pv
    from vtkmodules.vtkIOImage import vtkPNGWriter

    rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
    h, w = rgba.shape[:2]
    img = pv.ImageData(dimensions=(w, h, 1))
    img.point_data["rgba"] = rgba[::-1].reshape(-1, 4)
    wr = vtkPNGWriter()
    wr.SetFileName(str(filename))
    wr.SetInputData(img)
    wr.Write()
    if wr.GetErrorCode():   # VTK only logs a file it could not open
        raise OSError(f"cannot write {filename}")
    return str(filename)


def has_display() -> bool:
    """Whether a window can open here: an X or Wayland display on Linux and the BSDs;
    always on macOS and Windows, which have no ``DISPLAY``.

    Examples
    --------
    >>> from vesselvtk.render.view3d import has_display
    >>> isinstance(has_display(), bool)
    True
    """
    if not sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class TracedView:
    """A pyvista window showing the traced surface; it re-traces when the camera changes.

    The traced, shaded image is drawn as a 2D image actor behind an empty 3D scene whose
    bounds are the tree's, so pyvista's usual mouse interaction drives the camera; before
    every render the view checks whether the camera (or the window size) changed and, if
    so, traces a new frame (the device-resident :class:`~vesselvtk.render.trace.Tracer`).

    Parameters
    ----------
    tree_or_sdf : VesselTree or SkeletonSDF
    size : int or (w, h), default 512
    color_by, silhouette, contours, depth_shadows :
        As in :func:`render_png`.
    off_screen : bool, optional
        For scripts and tests. Default: pyvista's ``OFF_SCREEN``, and True where no window
        can open (:func:`has_display`).
    plotter : pyvista.Plotter, optional
        Draw into this plotter instead of a new one.

    Attributes
    ----------
    plotter : pyvista.Plotter
    frames : int
        Number of frames traced so far.
    last_ms : float
        Wall time of the last trace + shade in ms.

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.view3d import TracedView
    >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> view = TracedView(tree, size=64, off_screen=True, resolution=32)
    >>> rgba = view.update()
    >>> rgba.shape, view.frames
    ((64, 64, 4), 1)
    >>> view.close()
    """

    def __init__(self, tree_or_sdf, size=512, *, color_by="layout", silhouette=1.5,
                 contours=False, depth_shadows=False, off_screen=None, plotter=None,
                 resolution=128, device=None, azimuth=0.0, elevation=0.0, zoom=1.0):
        import pyvista as pv
        from vtkmodules.vtkRenderingCore import vtkActor2D, vtkImageMapper

        self.sdf = _as_sdf(tree_or_sdf, resolution, device)
        self.colors = edge_colors(self.sdf.tree, color_by)
        self.options = dict(silhouette=silhouette, contours=contours,
                            depth_shadows=depth_shadows)
        size = _size2(size)
        if off_screen is None:
            off_screen = bool(pv.OFF_SCREEN) or not has_display()
        self.plotter = plotter if plotter is not None else pv.Plotter(
            off_screen=off_screen, window_size=size)
        pl = self.plotter
        bounds = self.sdf.tree.surface_bounds
        box = pv.Box(bounds)
        pl.add_mesh(box, opacity=0.0, pickable=False, name="vesselvtk_bounds")
        cam = default_camera(bounds, size, azimuth=azimuth, elevation=elevation, zoom=zoom)
        vc = pl.camera
        vc.position, vc.focal_point, vc.up = cam.position, cam.focal_point, cam.view_up
        self._image = pv.ImageData(dimensions=(size[0], size[1], 1))
        self._image.point_data["rgba"] = np.zeros((size[0] * size[1], 4), np.uint8)
        mapper = vtkImageMapper()
        mapper.SetInputData(self._image)
        mapper.SetColorWindow(255.0)
        mapper.SetColorLevel(127.5)
        self._actor = vtkActor2D()
        self._actor.SetMapper(mapper)
        pl.renderer.AddViewProp(self._actor)
        self._tracer = None
        self._shader = None
        self._state = None
        self.frames = 0
        self.last_ms = 0.0
        self._obs = pl.renderer.AddObserver("StartEvent", self._on_render)

    def _camera_state(self):
        pl = self.plotter
        c = pl.renderer.GetActiveCamera()
        return (tuple(pl.window_size), c.GetPosition(), c.GetFocalPoint(), c.GetViewUp(),
                c.GetViewAngle(), c.GetParallelProjection(), c.GetParallelScale())

    def _on_render(self, *_):
        if self._camera_state() != self._state:
            self.update()

    def update(self) -> np.ndarray:
        """Trace and shade one frame for the plotter's current camera; returns the RGBA
        image (row 0 at the top) and puts it into the window."""
        import time

        pl = self.plotter
        t0 = time.perf_counter()
        size = tuple(int(v) for v in pl.window_size)
        if self._tracer is None or self._tracer.size != size:
            opt = self.options  # dmin / contour_dmin are read up to these widths only
            band = max(2.0, (opt["silhouette"] or 0.0) + 1.0,
                       (opt["silhouette"] or 1.5) + 1.0 if opt["contours"] else 0.0,
                       8.0 if opt["depth_shadows"] else 0.0)
            self._tracer = Tracer(self.sdf, size, cull_band=band)
            if self._image.dimensions[:2] != size:
                self._image.dimensions = (size[0], size[1], 1)
        bounds = self.sdf.tree.surface_bounds
        pl.renderer.ResetCameraClippingRange(*bounds)
        cam = Camera.from_vtk(pl.renderer.GetActiveCamera(), size)
        self._tracer.run(cam)
        # shading.shade's picture, computed on the device (frame.cl) from the tracer's buffers
        from .frame import DeviceShade

        if self._shader is None or self._shader.size != size:
            self._shader = DeviceShade(self.sdf.runtime, size, self.colors)
        opt = self.options
        self._shader.run(self._tracer, silhouette=opt["silhouette"] or 0.0,
                         contours=opt["contours"], depth_shadows=opt["depth_shadows"])
        rgba = self._shader.rgba()
        self._image.point_data["rgba"] = rgba[::-1].reshape(-1, 4)
        self._image.Modified()
        self._state = self._camera_state()
        self.frames += 1
        self.last_ms = 1e3 * (time.perf_counter() - t0)
        return rgba

    def show(self, **kwargs):
        """Open the window (blocks until it is closed); see ``pyvista.Plotter.show``."""
        return self.plotter.show(**kwargs)

    def close(self):
        """Close the window and release the tracer."""
        self.plotter.renderer.RemoveObserver(self._obs)
        self.plotter.close()
        self._tracer = None
        self._shader = None


def show(tree_or_sdf, size=512, **kwargs):
    """Open an interactive window with the traced surface (see :class:`TracedView`).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.render.view3d import show
    >>> show(vv.samples.liver_tree(n_edges=1000), silhouette=2)      # doctest: +SKIP
    """
    view = TracedView(tree_or_sdf, size, **kwargs)
    view.show()
    return view
