"""Pinhole and parallel cameras with VTK's conventions: matrices, per-pixel rays, unprojection.

A :class:`Camera` is a frozen snapshot of a VTK camera and an image size. Its matrices are
VTK's own (``GetModelViewTransformMatrix`` and ``GetProjectionTransformMatrix(aspect, -1, 1)``),
so a traced image and a VTK render of a mesh through the same camera line up pixel for pixel
and their depths can be composited.

Conventions
-----------
* Pixel ``(i, j)``: column ``i`` from the left, row ``j`` from the *bottom* (as in
  ``vtkImageData`` and VTK's z-buffer); its centre is at normalized device coordinates
  ``x = 2 (i + 0.5) / w - 1``, ``y = 2 (j + 0.5) / h - 1``.
* ``depth`` is VTK's z-buffer value in [0, 1]: ``(z_ndc + 1) / 2``; 0 at the near clipping
  plane, 1 at the far plane (and for the background).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Camera"]


def _matrix(vtk_matrix) -> np.ndarray:
    return np.array([[vtk_matrix.GetElement(r, c) for c in range(4)] for r in range(4)])


@dataclass(frozen=True)
class Camera:
    """A camera and an image size, with VTK's view and projection matrices.

    Parameters
    ----------
    position, focal_point, view_up : (3,) array_like
        As in ``vtkCamera``.
    view_angle : float, default: 30.0
        Vertical view angle in degrees (perspective).
    parallel_projection : bool, default: False
        Orthographic projection with half-height ``parallel_scale``.
    parallel_scale : float, default: 1.0
    clipping_range : (2,) array_like, default: (0.01, 1000.01)
        Near and far distances along the view direction.
    size : (2,) tuple of int, default: (512, 512)
        Image width and height in pixels.

    Examples
    --------
    >>> from vesselvtk.camera import Camera
    >>> cam = Camera(position=(0, 0, 10), focal_point=(0, 0, 0), view_up=(0, 1, 0),
    ...              clipping_range=(5, 15), size=(64, 48))
    >>> x, y, depth = cam.project([[0, 0, 0]])
    >>> float(x[0]), float(y[0])
    (31.5, 23.5)
    >>> cam.unproject(x, y, depth).round(6).tolist()
    [[0.0, 0.0, 0.0]]
    """

    position: tuple
    focal_point: tuple
    view_up: tuple = (0.0, 1.0, 0.0)
    view_angle: float = 30.0
    parallel_projection: bool = False
    parallel_scale: float = 1.0
    clipping_range: tuple = (0.01, 1000.01)
    size: tuple = (512, 512)

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def from_vtk(cls, camera, size=(512, 512), *, bounds=None) -> "Camera":
        """Snapshot a ``vtkCamera`` / ``pyvista.Camera``, or the camera of a ``pyvista.Plotter``.

        Parameters
        ----------
        camera : pyvista.Camera, vtk.vtkCamera or pyvista.Plotter
        size : (2,) tuple of int, default: (512, 512)
            Image width and height. Where ``camera`` is a plotter, its window size is used
            unless ``size`` is given explicitly.
        bounds : (6,) array_like, optional
            Reset the clipping range to enclose these bounds as VTK's renderer does
            (``ResetCameraClippingRange``).

        Examples
        --------
        >>> import pyvista as pv
        >>> from vesselvtk.camera import Camera
        >>> pl = pv.Plotter(off_screen=True, window_size=(320, 240))
        >>> _ = pl.add_mesh(pv.Sphere())
        >>> cam = Camera.from_vtk(pl)
        >>> cam.size
        (320, 240)
        >>> pl.close()
        """
        if hasattr(camera, "camera") and hasattr(camera, "renderer"):  # a pyvista Plotter
            plotter = camera
            if size == (512, 512):
                size = tuple(int(v) for v in plotter.window_size)
            camera = plotter.renderer.GetActiveCamera()
        if bounds is not None:
            from vtkmodules.vtkRenderingCore import vtkRenderer

            ren = vtkRenderer()
            ren.SetActiveCamera(camera)
            ren.ResetCameraClippingRange(*[float(b) for b in bounds])
        return cls(
            position=tuple(camera.GetPosition()),
            focal_point=tuple(camera.GetFocalPoint()),
            view_up=tuple(camera.GetViewUp()),
            view_angle=float(camera.GetViewAngle()),
            parallel_projection=bool(camera.GetParallelProjection()),
            parallel_scale=float(camera.GetParallelScale()),
            clipping_range=tuple(camera.GetClippingRange()),
            size=(int(size[0]), int(size[1])),
        )

    def to_vtk(self):
        """A new ``vtkCamera`` with these settings.

        Examples
        --------
        >>> from vesselvtk.camera import Camera
        >>> Camera(position=(0, 0, 5), focal_point=(0, 0, 0)).to_vtk().GetDistance()
        5.0
        """
        from vtkmodules.vtkRenderingCore import vtkCamera

        cam = vtkCamera()
        cam.SetPosition(*self.position)
        cam.SetFocalPoint(*self.focal_point)
        cam.SetViewUp(*self.view_up)
        cam.SetViewAngle(self.view_angle)
        cam.SetParallelProjection(self.parallel_projection)
        cam.SetParallelScale(self.parallel_scale)
        cam.SetClippingRange(*self.clipping_range)
        return cam

    # -- matrices ---------------------------------------------------------------------------
    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.size[0] / self.size[1]

    @property
    def view_matrix(self) -> np.ndarray:
        """(4, 4) world to eye coordinates (VTK's model-view matrix)."""
        return _matrix(self.to_vtk().GetModelViewTransformMatrix())

    @property
    def projection_matrix(self) -> np.ndarray:
        """(4, 4) eye to clip coordinates, ``z`` in [-1, 1] (VTK's projection matrix)."""
        return _matrix(self.to_vtk().GetProjectionTransformMatrix(self.aspect, -1.0, 1.0))

    @property
    def view_projection(self) -> np.ndarray:
        """(4, 4) world to clip coordinates."""
        return self.projection_matrix @ self.view_matrix

    @property
    def direction(self) -> np.ndarray:
        """Unit view direction, from the position to the focal point."""
        d = np.subtract(self.focal_point, self.position, dtype=np.float64)
        return d / np.linalg.norm(d)

    # -- mapping ------------------------------------------------------------------------------
    def pixel_ndc(self) -> tuple:
        """NDC x and y of every pixel centre, two (h, w) arrays (row 0 at the bottom)."""
        w, h = self.size
        x = 2.0 * (np.arange(w) + 0.5) / w - 1.0
        y = 2.0 * (np.arange(h) + 0.5) / h - 1.0
        return np.meshgrid(x, y)

    def unproject(self, x, y, depth) -> np.ndarray:
        """World positions of pixel coordinates ``x``, ``y`` and z-buffer ``depth``.

        ``x`` and ``y`` are in pixels, the centre of pixel ``(i, j)`` at ``(i, j)`` (row 0
        at the bottom), fractional values allowed. Returns shape ``x.shape + (3,)``.
        """
        w, h = self.size
        x, y, depth = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float),
                                          np.asarray(depth, float))
        ndc = np.stack([2.0 * (x + 0.5) / w - 1.0, 2.0 * (y + 0.5) / h - 1.0,
                        2.0 * depth - 1.0, np.ones_like(x)], axis=-1)
        world = ndc @ np.linalg.inv(self.view_projection).T
        return world[..., :3] / world[..., 3:4]

    def project(self, points) -> tuple:
        """Pixel coordinates ``x``, ``y`` (centre of pixel ``(i, j)`` at ``(i, j)``, row 0
        at the bottom) and z-buffer depth of world ``points`` (M, 3)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        clip = np.column_stack([pts, np.ones(len(pts))]) @ self.view_projection.T
        ndc = clip[:, :3] / clip[:, 3:4]
        w, h = self.size
        return ((ndc[:, 0] + 1.0) * 0.5 * w - 0.5, (ndc[:, 1] + 1.0) * 0.5 * h - 0.5,
                (ndc[:, 2] + 1.0) * 0.5)

    def focal_footprint(self) -> float:
        """World size of one pixel at the focal point (one pixel step at the image centre,
        at the focal point's depth).

        Examples
        --------
        >>> from vesselvtk.camera import Camera
        >>> cam = Camera(position=(0, 0, 10), focal_point=(0, 0, 0), view_angle=90.0,
        ...              size=(20, 20))
        >>> round(cam.focal_footprint(), 6)          # 2 * 10 * tan(45 deg) / 20
        1.0
        """
        w, h = self.size
        _, _, depth = self.project([self.focal_point])
        a, b = self.unproject([w / 2, w / 2 + 1], [h / 2, h / 2], [depth[0], depth[0]])
        return float(np.linalg.norm(b - a))

    def rays(self) -> tuple:
        """Per-pixel ray origins on the near plane and unit directions, each (h, w, 3).

        For a perspective camera all rays start on the near plane and point away from the
        camera position; for a parallel camera they are parallel to :attr:`direction`.

        Examples
        --------
        >>> from vesselvtk.camera import Camera
        >>> cam = Camera(position=(0, 0, 10), focal_point=(0, 0, 0), size=(4, 2))
        >>> origins, dirs = cam.rays()
        >>> origins.shape, float(abs(dirs[..., 2]).min()) > 0.9
        ((2, 4, 3), True)
        """
        w, h = self.size
        j, i = np.meshgrid(np.arange(h, dtype=float), np.arange(w, dtype=float), indexing="ij")
        near = self.unproject(i, j, np.zeros_like(i))
        far = self.unproject(i, j, np.ones_like(i))
        d = far - near
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return near, d

    def depth_of_distance(self, origins, directions, t) -> np.ndarray:
        """z-buffer depth of the points ``origins + t * directions`` (``t`` in world units)."""
        pts = np.asarray(origins) + np.asarray(t)[..., None] * np.asarray(directions)
        shape = pts.shape[:-1]
        return self.project(pts.reshape(-1, 3))[2].reshape(shape)
