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

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["Camera", "camera_coefficients"]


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

    def to_vtk(self, camera=None, *, clipping=True):
        """These settings on a ``vtkCamera``: ``camera`` (e.g. a renderer's active camera),
        or a new one; ``clipping=False`` leaves its clipping range to VTK.

        Examples
        --------
        >>> from vesselvtk.camera import Camera
        >>> Camera(position=(0, 0, 5), focal_point=(0, 0, 0)).to_vtk().GetDistance()
        5.0
        """
        if camera is None:
            from vtkmodules.vtkRenderingCore import vtkCamera
            camera = vtkCamera()
        camera.SetPosition(*self.position)
        camera.SetFocalPoint(*self.focal_point)
        camera.SetViewUp(*self.view_up)
        camera.SetViewAngle(self.view_angle)
        camera.SetParallelProjection(self.parallel_projection)
        camera.SetParallelScale(self.parallel_scale)
        if clipping:
            camera.SetClippingRange(*self.clipping_range)
        return camera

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
        inv = np.linalg.inv(self.view_projection)
        x = 2.0 * (np.arange(w) + 0.5) / w - 1.0
        y = 2.0 * (np.arange(h) + 0.5) / h - 1.0
        # homogeneous points are affine in the NDC x and y: one outer sum per plane
        rows = (x[None, :, None] * inv[:, 0] + y[:, None, None] * inv[:, 1])   # (h, w, 4)
        near = rows + (inv[:, 3] - inv[:, 2])
        far = rows + (inv[:, 3] + inv[:, 2])
        near = near[..., :3] / near[..., 3:]
        d = far[..., :3] / far[..., 3:] - near
        d /= np.sqrt(np.einsum("...c,...c->...", d, d))[..., None]
        return near, d

    def depth_of_distance(self, origins, directions, t) -> np.ndarray:
        """z-buffer depth of the points ``origins + t * directions`` (``t`` in world units)."""
        pts = np.asarray(origins) + np.asarray(t)[..., None] * np.asarray(directions)
        shape = pts.shape[:-1]
        return self.project(pts.reshape(-1, 3))[2].reshape(shape)


def as_camera(camera, size, bounds=None) -> Camera:
    """A :class:`vesselvtk.camera.Camera` of ``size`` from a vesselvtk ``Camera``, a
    ``pyvista.Camera`` / ``vtkCamera`` or a ``pyvista.Plotter``.

    Examples
    --------
    >>> from vesselvtk.camera import Camera
    >>> from vesselvtk.camera import as_camera
    >>> c = Camera(position=(0, 0, 10), focal_point=(0, 0, 0))
    >>> as_camera(c, (32, 16)).size
    (32, 16)
    """
    size = (int(size[0]), int(size[1]))
    if isinstance(camera, Camera):
        if tuple(camera.size) == size:
            return camera
        return dataclasses.replace(camera, size=size)
    if hasattr(camera, "camera") and hasattr(camera, "renderer"):  # pyvista Plotter
        camera = camera.renderer.GetActiveCamera()
    if not hasattr(camera, "GetPosition"):
        raise TypeError(f"not a camera: {type(camera).__name__}")
    return Camera.from_vtk(camera, size, bounds=bounds)


def default_camera(bounds, size=(512, 512), *, azimuth=0.0, elevation=0.0, zoom=1.0,
                   view_angle=30.0) -> Camera:
    """A camera that frames ``bounds`` as ``pyvista``'s ``reset_camera`` does, looking down
    the -y axis (z up), then rotated by ``azimuth`` / ``elevation`` (degrees) about the
    focal point and zoomed by ``zoom``.

    Examples
    --------
    >>> from vesselvtk.camera import default_camera
    >>> cam = default_camera((-1, 1, -1, 1, -1, 1), (64, 64), azimuth=30)
    >>> cam.size
    (64, 64)
    """
    from vtkmodules.vtkRenderingCore import vtkCamera, vtkRenderer

    b = [float(v) for v in bounds]
    c = np.array([(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2])
    cam = vtkCamera()
    cam.SetViewAngle(view_angle)
    cam.SetFocalPoint(*c)
    cam.SetPosition(*(c - np.array([0.0, 1.0, 0.0])))
    cam.SetViewUp(0.0, 0.0, 1.0)
    ren = vtkRenderer()
    ren.SetActiveCamera(cam)
    ren.ResetCamera(*b)
    cam.Azimuth(float(azimuth))
    cam.Elevation(float(elevation))
    cam.OrthogonalizeViewUp()
    cam.Zoom(float(zoom))
    ren.ResetCameraClippingRange(*b)
    return Camera.from_vtk(cam, tuple(int(v) for v in size))


def orbit_camera(sdf_or_bounds, size=(512, 512), *, azimuth=0.0, elevation=20.0, zoom=1.0):
    """A camera orbiting the centre of a :class:`~vesselvtk.SkeletonSDF` (or bounds).

    Examples
    --------
    >>> from vesselvtk.camera import orbit_camera
    >>> orbit_camera((0, 10, 0, 10, 0, 10), (32, 32)).size
    (32, 32)
    """
    b = getattr(sdf_or_bounds, "bounds", sdf_or_bounds)
    b = np.asarray(b, float).reshape(-1)
    lo, hi = b[0::2], b[1::2]
    c = 0.5 * (lo + hi)
    rad = 0.5 * np.linalg.norm(hi - lo)
    dist = rad / np.tan(np.radians(15.0)) / zoom
    a, e = np.radians(azimuth), np.radians(elevation)
    pos = c + dist * np.array([np.sin(a) * np.cos(e), -np.cos(a) * np.cos(e), np.sin(e)])
    return Camera(position=tuple(pos), focal_point=tuple(c), view_up=(0.0, 0.0, 1.0),
                  view_angle=30.0, clipping_range=(max(dist - 1.2 * rad, 1e-3 * dist),
                                                   dist + 1.2 * rad), size=tuple(size))


_BIG = 1.0e38  # no far limit on the ray length (coefficient 28)


def camera_coefficients(cam: Camera, origin) -> np.ndarray:
    """The 32 float32 coefficients the ray kernels read per frame, in a grid's local
    coordinates (``world - origin``), computed in float64: ``[0:3]`` the ray origin on the
    near plane at NDC (0, 0) and ``[3:6]``, ``[6:9]`` its steps per unit NDC x and y;
    ``[9:12]`` the (unnormalised) ray direction and ``[12:15]``, ``[15:18]`` its steps;
    ``[18:22]``, ``[22:26]`` rows 2 and 3 of the local view-projection matrix (the z-buffer
    depth ``0.5 z / w + 0.5``); ``[26]`` the pixel footprint on the near plane and ``[27]``
    its growth per unit ray length; ``[28]`` the largest ray length.

    Examples
    --------
    >>> from vesselvtk.camera import Camera, camera_coefficients
    >>> cam = Camera(position=(0, 0, 10), focal_point=(0, 0, 0), clipping_range=(1, 100),
    ...              size=(64, 64))
    >>> c = camera_coefficients(cam, (0, 0, 0))
    >>> c.shape, c.dtype.name, [round(float(v), 3) for v in c[0:3]]
    ((32,), 'float32', [0.0, 0.0, 9.0])
    """
    w, h = cam.size
    vp = cam.view_projection @ np.array([[1, 0, 0, origin[0]], [0, 1, 0, origin[1]],
                                         [0, 0, 1, origin[2]], [0, 0, 0, 1.0]])
    inv = np.linalg.inv(vp)

    def unp(x, y, z):
        p = inv @ np.array([x, y, z, 1.0])
        return p[:3] / p[3]

    n0, f0 = unp(0, 0, -1), unp(0, 0, 1)
    nxv, nyv = unp(1, 0, -1) - n0, unp(0, 1, -1) - n0
    fx, fy = unp(1, 0, 1) - f0, unp(0, 1, 1) - f0
    d0 = f0 - n0
    c = np.zeros(32)
    c[0:3], c[3:6], c[6:9] = n0, nxv, nyv
    c[9:12], c[12:15], c[15:18] = d0, fx - nxv, fy - nyv
    c[18:22], c[22:26] = vp[2], vp[3]
    ny, fyn, dn = np.linalg.norm(nyv), np.linalg.norm(fy), np.linalg.norm(d0)
    c[26] = 2.0 * ny / h                       # pixel footprint on the near plane
    c[27] = 2.0 * (fyn - ny) / h / dn          # its growth per unit t
    c[28] = _BIG
    return c.astype(np.float32)
