"""SDF algebra, carving shapes, composite scenes traced directly, closest-segment transfer.

The "SDF features" of Lichtenberg et al. (VCBM 2019, section 5, Fig. 11): distance
volumes combine by Boolean operations (union ``min(a, b)``, intersection ``max(a, b)``,
difference ``max(a, -b)``, a smooth union with a radius), carving shapes cut the organ
open ("a cut always produces a valid surface and the implicit surface appears like a solid
object"), and the closest-segment look-up transfers vessel data to other surfaces
(the tumour coloured by its nearest vessel, Fig. 11 left). Formulas:
``shared/reference/algorithms.md`` section 11. Intersection and difference are lower
bounds of the true distance (never above it), so sphere tracing them stays safe, and their
zero sets are exact.

:class:`Scene` composes a vessel tree (exact: segment ids, thin vessels kept), an organ
carved by a shape, and further solid parts, and traces the composed field on the device
(``kernels/scene.cl``) into a G-buffer with the arrays and conventions of
:func:`vesselvtk.render.trace.trace`; every hit carries a label: the edge id of a vessel,
else ``-1 - k`` for part ``k`` (``k = 1`` the organ, ``2`` the cut face, ``3 + i`` the
``i``-th extra part), never the background's ``-1``. :class:`SceneTracer` traces it frame
after frame into persistent device buffers (the S3 of
:class:`vesselvtk.render.frame.FramePipeline` for a Scene).

Examples
--------
>>> import vesselvtk as vv
>>> from vesselvtk.samples import liver_scene
>>> s = liver_scene()                                                     # doctest: +SKIP
>>> scene = vv.Scene(s["tree"], organ=s["liver"],
...                  carve=vv.carve.sphere((-30, 10, 10), 30))             # doctest: +SKIP
>>> g = scene.trace(camera, size=(512, 512))                             # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from .camera import as_camera, default_camera
from .cl import UNEVEN_LOCAL_SIZE, nd_range
from .geometry import as_points, exact_sdf
from .io import as_dataset
from .triangle_sdf import MeshSDF, mesh_sdf
from .sdf import SkeletonSDF

__all__ = ["GridMismatchError", "Scene", "SceneTracer", "carve", "expose", "transfer", "sdf_union", "sdf_intersection",
           "sdf_difference", "sdf_smooth_union", "sample_volume", "ORGAN_LABEL", "CUT_LABEL"]

#: Labels of the non-vessel parts of a :class:`Scene` (``segment`` of a hit).
ORGAN_LABEL = -2
CUT_LABEL = -3
PART_LABEL0 = -4


class GridMismatchError(ValueError):
    """Volumes combined voxel by voxel are not on the same grid."""


# --------------------------------------------------------------------------------------
# algebra


def _image(vol, what="volume"):
    """The ImageData of a SkeletonSDF / MeshSDF / ImageData with point data ``sdf``."""
    img = vol if hasattr(vol, "dimensions") else getattr(vol, "volume", vol)
    if not hasattr(img, "dimensions") or "sdf" not in getattr(img, "point_data", {}):
        raise TypeError(f"{what}: expected an ImageData with point data 'sdf' (or a "
                        f"SkeletonSDF / MeshSDF), got {type(vol).__name__}")
    return img


def _grid(img):
    return (tuple(int(v) for v in img.dimensions), np.asarray(img.origin, np.float64),
            np.asarray(img.spacing, np.float64))


def _same_grid(imgs):
    d0, o0, h0 = _grid(imgs[0])
    for k, img in enumerate(imgs[1:], 1):
        d, o, h = _grid(img)
        if d != d0 or not np.allclose(h, h0, rtol=1e-9, atol=0) or \
                not np.allclose(o, o0, rtol=0, atol=1e-6 * float(h0.min())):
            raise GridMismatchError(
                f"volume {k} is on another grid: dims {d}, origin {tuple(np.round(o, 6))}, "
                f"spacing {tuple(np.round(h, 6))} vs volume 0: dims {d0}, origin "
                f"{tuple(np.round(o0, 6))}, spacing {tuple(np.round(h0, 6))}; build them with "
                f"like= (mesh_sdf) or reference_image= (SkeletonSDF)")


def _result(like, sdf, part):
    import pyvista as pv
    out = pv.ImageData(dimensions=like.dimensions, spacing=like.spacing, origin=like.origin)
    out.point_data["sdf"] = np.asarray(sdf, np.float32)
    out.point_data["part"] = np.asarray(part, np.int32)
    out.set_active_scalars("sdf")
    return out


def _combine(vols, pick_max, what):
    if len(vols) < 1:
        raise ValueError(f"{what} needs at least one volume")
    imgs = [_image(v, f"{what} volume {k}") for k, v in enumerate(vols)]
    _same_grid(imgs)
    stack = np.stack([np.asarray(i.point_data["sdf"], np.float32) for i in imgs])
    part = np.argmax(stack, 0) if pick_max else np.argmin(stack, 0)
    return _result(imgs[0], np.take_along_axis(stack, part[None], 0)[0], part)


def sdf_union(*volumes):
    """Union of distance volumes on one grid: ``min`` (exact outside all of them).

    Parameters
    ----------
    *volumes : pyvista.ImageData (point data ``sdf``), SkeletonSDF or MeshSDF

    Returns
    -------
    pyvista.ImageData
        New image on the same grid: ``sdf`` (float32) and ``part`` (int32, the index of the
        volume attaining the minimum). The inputs are not modified.

    Raises
    ------
    GridMismatchError
        When the grids differ (dims, origin or spacing), before anything is allocated.

    Examples
    --------
    >>> import numpy as np, pyvista as pv
    >>> from vesselvtk.scene import carve, sdf_union
    >>> grid = pv.ImageData(dimensions=(9, 9, 9), spacing=(1, 1, 1), origin=(-4, -4, -4))
    >>> a = carve.sphere((-1, 0, 0), 2).on_grid(grid)
    >>> b = carve.sphere((1, 0, 0), 2).on_grid(grid)
    >>> u = sdf_union(a, b)
    >>> float(u.point_data["sdf"].min()), sorted(set(u.point_data["part"].tolist()))
    (-2.0, [0, 1])
    """
    return _combine(volumes, False, "sdf_union")


def sdf_intersection(*volumes):
    """Intersection of distance volumes on one grid: ``max`` (a lower bound of the true
    distance; the zero set is exact). Returns a new ImageData (``sdf``, ``part``).

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.scene import carve, sdf_intersection
    >>> grid = pv.ImageData(dimensions=(9, 9, 9), origin=(-4, -4, -4))
    >>> i = sdf_intersection(carve.sphere((-1, 0, 0), 2).on_grid(grid),
    ...                      carve.sphere((1, 0, 0), 2).on_grid(grid))
    >>> float(i.point_data["sdf"].min())
    -1.0
    """
    return _combine(volumes, True, "sdf_intersection")


def sdf_difference(a, b):
    """``a`` with ``b`` carved out: ``max(a, -b)`` (a lower bound; the zero set is exact
    and closed: "a cut always produces a valid surface", seed section 5). Returns a new
    ImageData: ``sdf`` and ``part`` (0 where ``a`` attains it, 1 on the cut side).

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.scene import carve, sdf_difference
    >>> grid = pv.ImageData(dimensions=(9, 9, 9), origin=(-4, -4, -4))
    >>> d = sdf_difference(carve.box((-3, 3, -3, 3, -3, 3)).on_grid(grid),
    ...                    carve.sphere((3, 0, 0), 2).on_grid(grid))
    >>> float(d.point_data["sdf"][d.find_closest_point((3, 0, 0))])
    2.0
    """
    ia, ib = _image(a, "sdf_difference a"), _image(b, "sdf_difference b")
    _same_grid([ia, ib])
    va = np.asarray(ia.point_data["sdf"], np.float32)
    vb = -np.asarray(ib.point_data["sdf"], np.float32)
    part = (vb > va).astype(np.int32)
    return _result(ia, np.maximum(va, vb), part)


def sdf_smooth_union(a, b, radius):
    """Smooth union with blending radius ``k``: ``h = clamp(0.5 + 0.5 (b - a) / k, 0, 1)``,
    ``d = mix(b, a, h) - k h (1 - h)`` (polynomial smooth minimum; a lower bound of
    ``min(a, b)``, equal to it where ``|a - b| >= k``). Returns a new ImageData.

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.scene import carve, sdf_smooth_union
    >>> grid = pv.ImageData(dimensions=(9, 9, 9), origin=(-4, -4, -4))
    >>> s = sdf_smooth_union(carve.sphere((-2, 0, 0), 1).on_grid(grid),
    ...                      carve.sphere((2, 0, 0), 1).on_grid(grid), radius=2.0)
    >>> float(s.point_data["sdf"][s.find_closest_point((0, 0, 0))])
    0.5
    """
    k = float(radius)
    if not k > 0:
        raise ValueError(f"radius must be positive, got {radius}")
    ia, ib = _image(a, "sdf_smooth_union a"), _image(b, "sdf_smooth_union b")
    _same_grid([ia, ib])
    va = np.asarray(ia.point_data["sdf"], np.float64)
    vb = np.asarray(ib.point_data["sdf"], np.float64)
    h = np.clip(0.5 + 0.5 * (vb - va) / k, 0.0, 1.0)
    d = vb + h * (va - vb) - k * h * (1.0 - h)
    return _result(ia, d, (va > vb).astype(np.int32))


def sample_volume(img, points):
    """Trilinear samples (float64) of an ImageData's ``sdf`` at world points, clamped to the
    grid box as the kernels clamp (the continuous field every part of a :class:`Scene` is).

    Examples
    --------
    >>> import pyvista as pv
    >>> from vesselvtk.scene import carve, sample_volume
    >>> grid = pv.ImageData(dimensions=(5, 5, 5), origin=(-2, -2, -2))
    >>> sample_volume(carve.box((-1, 1, -1, 1, -1, 1)).on_grid(grid), [[0.5, 0, 0]]).tolist()
    [-0.5]
    """
    from scipy.ndimage import map_coordinates

    (nx, ny, nz), o, h = _grid(img)
    p = (np.asarray(points, np.float64).reshape(-1, 3) - o) / h
    vol = np.asarray(img.point_data["sdf"], np.float64).reshape(nz, ny, nx)
    return map_coordinates(vol, [p[:, 2], p[:, 1], p[:, 0]], order=1, mode="nearest")


# --------------------------------------------------------------------------------------
# carving shapes


class CarveShape:
    """A carving shape: an exact signed distance (float64) and its volume on a grid."""

    name = "shape"

    def distance(self, points) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def on_grid(self, like):
        """The shape's distance volume on the grid of ``like`` (ImageData, SkeletonSDF,
        MeshSDF): a new ImageData with point data ``sdf`` (float32)."""
        import pyvista as pv
        if hasattr(like, "dims") and hasattr(like, "origin"):
            dims, origin, spacing = like.dims, like.origin, like.spacing
        else:
            img = like if hasattr(like, "dimensions") else like.volume
            dims, origin, spacing = img.dimensions, img.origin, img.spacing
        out = pv.ImageData(dimensions=tuple(dims), spacing=tuple(spacing), origin=tuple(origin))
        out.point_data["sdf"] = self.distance(np.asarray(out.points)).astype(np.float32)
        out.set_active_scalars("sdf")
        return out


class _Sphere(CarveShape):
    name = "sphere"

    def __init__(self, centre, radius):
        self.centre = np.asarray(centre, np.float64).reshape(3)
        self.radius = float(radius)
        if not self.radius > 0:
            raise ValueError(f"sphere radius must be positive, got {radius}")

    def distance(self, points):
        p = np.asarray(points, np.float64).reshape(-1, 3)
        return np.linalg.norm(p - self.centre, axis=1) - self.radius

    def __repr__(self):
        return f"carve.sphere({tuple(float(v) for v in self.centre.round(3))}, {self.radius:g})"


class _Box(CarveShape):
    name = "box"

    def __init__(self, bounds):
        b = np.asarray(bounds, np.float64).reshape(3, 2)
        if np.any(b[:, 1] <= b[:, 0]):
            raise ValueError(f"box bounds must be (xmin, xmax, ymin, ymax, zmin, zmax) with "
                             f"min < max, got {tuple(bounds)}")
        self.bounds = b

    def distance(self, points):
        p = np.asarray(points, np.float64).reshape(-1, 3)
        c = self.bounds.mean(1)
        half = 0.5 * (self.bounds[:, 1] - self.bounds[:, 0])
        q = np.abs(p - c) - half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(1), 0.0)

    def __repr__(self):
        return f"carve.box({tuple(float(v) for v in self.bounds.ravel().round(3))})"


class _Offset(CarveShape):
    """A tumour's distance minus a margin. A mesh gets its own exact volume with voxels of
    0.4 margin (the band, two voxel diagonals, then reaches 1.39 margins from the tumour,
    so the offset surface and 0.39 margins around it are exact), sampled trilinearly."""

    name = "offset"

    def __init__(self, shape, margin, max_resolution=160):
        self.margin = float(margin)
        self.source = shape
        if hasattr(shape, "faces") and hasattr(shape, "n_points"):
            b = np.asarray(shape.bounds).reshape(3, 2)
            ext = float((b[:, 1] - b[:, 0]).max()) + 2 * abs(self.margin)
            h = 0.4 * abs(self.margin) if self.margin else ext / 64
            h = max(h, ext / max_resolution)
            self._img = mesh_sdf(shape, spacing=h, padding=abs(self.margin) + 2 * h)
        else:
            self._img = _image(shape, "carve.offset")

    def distance(self, points):
        """Trilinear in the tumour's volume minus the margin, plus the distance to that
        volume's box outside it (a lower bound there)."""
        img = self._img
        p = np.asarray(points, np.float64).reshape(-1, 3)
        d = sample_volume(img, p)
        b = np.asarray(img.bounds).reshape(3, 2)
        out = np.linalg.norm(np.maximum(np.maximum(b[:, 0] - p, p - b[:, 1]), 0.0), axis=1)
        return d + out - self.margin

    def __repr__(self):
        return f"carve.offset(<{type(self.source).__name__}>, {self.margin:g})"


class carve:  # noqa: N801 - a namespace, used as vv.carve.sphere(...)
    """Carving shapes for :func:`sdf_difference` and :class:`Scene` (``vv.carve``).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> s = vv.carve.sphere((0, 0, 0), 30)
    >>> s.distance([[40, 0, 0]]).tolist()
    [10.0]
    >>> vv.carve.box((-1, 1, -1, 1, -1, 1)).distance([[0, 0, 3]]).tolist()
    [2.0]
    """

    @staticmethod
    def sphere(centre, radius) -> CarveShape:
        """A ball of ``radius`` around ``centre`` (exact distance)."""
        return _Sphere(centre, radius)

    @staticmethod
    def box(bounds) -> CarveShape:
        """An axis-aligned box (xmin, xmax, ymin, ymax, zmin, zmax) (exact distance)."""
        return _Box(bounds)

    @staticmethod
    def offset(tumour, margin) -> CarveShape:
        """A tumour (closed mesh or its distance volume) grown by a safety ``margin``
        (its distance minus the margin)."""
        return _Offset(tumour, margin)


# --------------------------------------------------------------------------------------
# the composite scene


def _bounds_union(*bounds):
    b = np.array([np.asarray(x, np.float64).reshape(3, 2) for x in bounds if x is not None])
    return tuple(np.column_stack([b[:, :, 0].min(0), b[:, :, 1].max(0)]).ravel())


class Scene:
    """A composite of a vessel tree (exact), an organ carved by a shape, and solid parts.

    ``F = min(vessels, max(organ, -carve), part_1, ...)``: the organ drawn as a solid with
    the vessels exposed inside the carved region (seed Fig. 11 right); the cut is always a
    closed surface. Traced directly on the device (``kernels/scene.cl``).

    Parameters
    ----------
    tree : VesselTree or SkeletonSDF
        The vessels; a tree is built into a SkeletonSDF whose grid also covers the organ
        and the parts (``resolution`` voxels along the longest axis).
    organ : pyvista.PolyData (closed mesh) or ImageData / MeshSDF on the SDF's grid, optional
    carve : CarveShape (``vv.carve.*``) or ImageData on the grid, optional
        Cut out of the organ (needs ``organ``).
    parts : sequence of meshes or volumes, optional
        Further solids (e.g. tumours), not carved.
    resolution : int, default 128
    device : str, optional

    Attributes
    ----------
    sdf : SkeletonSDF
    organ, carve_volume : pyvista.ImageData or None
    parts : list of pyvista.ImageData
    labels : dict of str to int
        ``{"organ": -2, "cut": -3, "part 0": -4, ...}``

    Examples
    --------
    >>> import pyvista as pv
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[-8, 0, 0], [8, 0, 0]], [1.5, 1.0], [-1, 0])
    >>> scene = vv.Scene(tree, organ=pv.Icosphere(radius=6.0, nsub=3),
    ...                  carve=vv.carve.box((0, 10, -10, 10, -10, 10)), resolution=48)
    >>> scene.distance([[-7, 0, 0], [3, 0, 0], [0, 0, 8]]).round(2).tolist()
    [-1.47, -1.16, 2.01]
    >>> scene.label([[-3, 0, 6.1], [1, 0, 5.5]]).tolist()
    [-2, -3]
    """

    def __init__(self, tree, *, organ=None, carve=None, parts=(), resolution=128, device=None):
        if carve is not None and organ is None:
            raise ValueError("carve= needs an organ= to cut")
        meshes = [x for x in (organ, *parts) if hasattr(x, "faces") and hasattr(x, "n_points")]
        if isinstance(tree, SkeletonSDF):
            sdf = tree
        else:
            ref = next((_image(x) for x in (organ, *parts)
                        if x is not None and not (hasattr(x, "faces") and hasattr(x, "n_points"))),
                       None)
            if ref is not None:
                sdf = SkeletonSDF(tree, reference_image=ref, device=device)
            else:
                tb = tree.surface_bounds if hasattr(tree, "surface_bounds") else tree.bounds
                bounds = _bounds_union(tb, *(m.bounds for m in meshes))
                rmax = float(np.max(tree.radii))
                sdf = SkeletonSDF(tree, resolution=resolution, bounds=bounds,
                                  padding=max(2.0 * rmax, 1e-3), device=device)
        self.sdf = sdf
        self.tree = sdf.tree

        def vol(x, what):
            if x is None:
                return None
            if hasattr(x, "faces") and hasattr(x, "n_points"):
                return MeshSDF(x, like=sdf, device=device).volume
            if isinstance(x, CarveShape):
                return x.on_grid(sdf)
            img = _image(x, what)
            _same_grid([sdf.volume, img])
            return img

        self.organ = vol(organ, "organ")
        self.carve_volume = vol(carve, "carve")
        self.carve = carve
        self.parts = [vol(p, f"part {k}") for k, p in enumerate(parts)]
        self.labels = {"organ": ORGAN_LABEL, "cut": CUT_LABEL,
                       **{f"part {k}": PART_LABEL0 - k for k in range(len(self.parts))}}
        self._tracer = None

    # -- the composed field on the host (float64; the oracle of the kernel) ----------------
    def _fields(self, points):
        p = np.asarray(points, np.float64).reshape(-1, 3)
        d, seg = exact_sdf(self.tree, p)
        fields = [(d, np.asarray(seg, np.int64))]
        if self.organ is not None:
            o = sample_volume(self.organ, p)
            lab = np.full(len(p), ORGAN_LABEL)
            if self.carve_volume is not None:
                c = -sample_volume(self.carve_volume, p)
                lab = np.where(c > o, CUT_LABEL, lab)
                o = np.maximum(o, c)
            fields.append((o, lab))
        for k, img in enumerate(self.parts):
            fields.append((sample_volume(img, p), np.full(len(p), PART_LABEL0 - k)))
        return fields

    def distance(self, points) -> np.ndarray:
        """The composed field ``F`` at world points (float64: exact vessel distances,
        trilinear volumes), the field :meth:`trace` finds the zero set of.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [1.0, 1.0], [-1, 0])
        >>> vv.Scene(tree, resolution=32).distance([[5, 3, 0]]).round(6).tolist()
        [2.0]
        """
        fields = self._fields(points)
        return np.min(np.stack([f[0] for f in fields]), axis=0)

    def label(self, points) -> np.ndarray:
        """The label of the part attaining ``F`` at world points (edge id or -2, -3, ...)."""
        fields = self._fields(points)
        vals = np.stack([f[0] for f in fields])
        labs = np.stack([f[1] for f in fields])
        k = np.argmin(vals, axis=0)
        return labs[k, np.arange(vals.shape[1])]

    # -- tracing ---------------------------------------------------------------------------
    def _rays(self, cam):
        """Ray origins (near plane) and directions, and each ray's interval in the grid box."""
        o, d = cam.rays()
        o = o.reshape(-1, 3)
        d = d.reshape(-1, 3)
        lo = np.asarray(self.sdf.bounds[::2])
        hi = np.asarray(self.sdf.bounds[1::2])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            ta, tb = (lo - o) * inv, (hi - o) * inv
        ta = np.where(np.isnan(ta), -np.inf, ta)
        tb = np.where(np.isnan(tb), np.inf, tb)
        t0 = np.maximum(np.minimum(ta, tb).max(1), 0.0)
        t1 = np.maximum(ta, tb).min(1)
        return o, d, t0, t1

    def default_camera(self, size=(512, 512), **kwargs):
        """A camera framing the scene's grid (:func:`vesselvtk.camera.default_camera`)."""
        return default_camera(self.sdf.bounds, size, **kwargs)

    def view_of(self, point, size=(512, 512), *, distance=None, view_angle=30.0):
        """A camera looking at ``point`` from outside the organ, along the direction from
        the point to the organ's nearest surface voxel (the way into a carve around it).

        Examples
        --------
        >>> import pyvista as pv
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
        >>> s = vv.Scene(tree, organ=pv.Icosphere(radius=8, nsub=2), resolution=32)
        >>> cam = s.view_of((0, 0, 5), size=(64, 64))
        >>> [round(float(v)) for v in cam.direction]
        [0, 0, -1]
        """
        from .camera import Camera

        c = np.asarray(point, np.float64).reshape(3)
        b = np.asarray(self.sdf.bounds).reshape(3, 2)
        ext = float((b[:, 1] - b[:, 0]).max())
        out = None
        if self.organ is not None:
            d = np.asarray(self.organ.point_data["sdf"])
            pts = np.asarray(self.organ.points)
            surf = np.flatnonzero(np.abs(d) < 2.0 * self.sdf.voxel_diagonal)
            if surf.size:
                k = surf[np.argmin(np.linalg.norm(pts[surf] - c, axis=1))]
                out = pts[k] - c
        if out is None or np.linalg.norm(out) < 1e-9:
            out = c - b.mean(1)
        if np.linalg.norm(out) < 1e-9:
            out = np.array([0.0, -1.0, 0.0])
        out = out / np.linalg.norm(out)
        dist = 1.4 * ext if distance is None else float(distance)
        up = np.array([0.0, 0.0, 1.0]) if abs(out[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        return Camera(position=tuple(c + dist * out), focal_point=tuple(c), view_up=tuple(up),
                      view_angle=float(view_angle),
                      clipping_range=(max(dist - 1.5 * ext, 1e-3 * dist), dist + 1.5 * ext),
                      size=(int(size[0]), int(size[1])))

    def trace(self, camera=None, size=(512, 512), *, eps=None, max_steps=1024):
        """Sphere trace the composed field into a G-buffer (``kernels/scene.cl``).

        Parameters
        ----------
        camera : vesselvtk.camera.Camera, pyvista.Camera, vtkCamera or Plotter, optional
            Default: :meth:`default_camera`.
        size : (w, h), default (512, 512)
        eps : float, optional
            Hit threshold (world units); default 1e-3 voxel diagonals.
        max_steps : int, default 1024

        Returns
        -------
        pyvista.ImageData
            ``w x h x 1``, row 0 at the bottom, with the arrays of
            :func:`vesselvtk.render.trace.trace`: ``depth`` (VTK z-buffer, 1 on
            background), ``t`` (from the ray origin on the near plane, inf on background),
            ``position`` (world, NaN on background), ``normal`` (unit gradient of ``F`` by
            central differences), ``segment`` (edge id; -2 organ, -3 cut face, -4 - i part
            i; -1 background), ``mask``, ``dmin`` / ``dmin_t`` / ``dmin_position``,
            ``contour_dmin`` / ``contour_t`` / ``contour_position`` (local minima of ``F``
            along the ray before the hit) and ``steps``.

        Examples
        --------
        >>> import vesselvtk as vv
        >>> from vesselvtk.camera import Camera
        >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
        >>> cam = Camera(position=(0, 0, 30), focal_point=(0, 0, 0), clipping_range=(1, 100))
        >>> g = vv.Scene(tree, resolution=32).trace(cam, size=(32, 32))
        >>> g.dimensions, int(g.point_data["segment"].max())
        ((32, 32, 1), 1)
        """
        import pyopencl as cl

        size = (int(size[0]), int(size[1]))
        cam = as_camera(camera, size) if camera is not None else self.default_camera(size)
        sdf = self.sdf
        rt = sdf.runtime
        ctx, q = rt.context, rt.queue
        mf = cl.mem_flags
        prg = rt.program("scene.cl", tuple(getattr(sdf, "kernel_options", ())))
        o, d, t0, t1 = self._rays(cam)
        n = len(o)
        rays = np.zeros((n, 8), np.float32)
        rays[:, 0:3] = o - sdf.origin
        rays[:, 3:6] = d
        rays[:, 6] = t0
        rays[:, 7] = t1
        rbuf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=rays)
        names = (("t", np.float32, 1), ("position", np.float32, 3), ("normal", np.float32, 3),
                 ("segment", np.int32, 1), ("dmin", np.float32, 1), ("dmin_t", np.float32, 1),
                 ("contour_dmin", np.float32, 1), ("contour_t", np.float32, 1),
                 ("steps", np.int32, 1))
        bufs = {k: cl.Buffer(ctx, mf.WRITE_ONLY, 4 * c * n) for k, _, c in names}
        eps = self.hit_eps if eps is None else float(eps)
        ev = rt.kernel(prg, "trace_scene")(
            q, *nd_range((n,)), *self._field_args(), rbuf, np.int32(n), np.float32(eps),
            np.int32(max_steps), *(bufs[k] for k, _, _ in names), wait_for=[sdf.done_event])
        a = {}
        for k, dt, c in names:
            a[k] = np.empty((n, c) if c > 1 else n, dt)
            cl.enqueue_copy(q, a[k], bufs[k], wait_for=[ev], is_blocking=False)
        q.finish()
        from .cl import profile_ms
        self.kernel_ms = profile_ms(ev)
        return self._gbuffer(cam, o, d, a)

    @property
    def hit_eps(self) -> float:
        """The default hit threshold of :meth:`trace` and :class:`SceneTracer` (world units):
        1e-3 voxel diagonals."""
        return 1e-3 * float(self.sdf.voxel_diagonal)

    def _volume_buffer(self):
        """The organ, carve and part volumes in one read-only device buffer, uploaded once
        per scene (shared by :meth:`trace` and every :class:`SceneTracer`)."""
        import pyopencl as cl

        vols = [v for v in (self.organ, self.carve_volume) if v is not None] + self.parts
        nv = max(sum(int(v.n_points) for v in vols), 1)
        if self._tracer is None or self._tracer[0] != nv:
            if vols:
                vh = np.concatenate([np.asarray(v.point_data["sdf"], np.float32) for v in vols])
            else:
                vh = np.zeros(1, np.float32)
            rt = self.sdf.runtime
            self._tracer = (len(vh), cl.Buffer(rt.context, cl.mem_flags.READ_ONLY |
                                               cl.mem_flags.COPY_HOST_PTR, hostbuf=vh))
        return self._tracer[1]

    def _field_args(self):
        """The kernel arguments of the composed field (``SCENE_FIELD_ARGS`` of scene.cl)."""
        sdf = self.sdf
        nx, ny, nz = sdf.dims
        ncx, ncy, ncz = sdf.cell_dims
        return (sdf.segments_buf, sdf.cell_offsets_buf, sdf.cell_lists_buf, sdf.cell_bound_buf,
                *(np.int32(v) for v in (nx, ny, nz, ncx, ncy, ncz)),
                *(np.float32(v) for v in sdf.spacing), np.float32(sdf.list_threshold),
                self._volume_buffer(), np.int32(self.organ is not None),
                np.int32(self.carve_volume is not None), np.int32(len(self.parts)))

    def _gbuffer(self, cam, o, d, a):
        import pyvista as pv
        w, h = cam.size
        seg = a["segment"]
        hit = seg != -1
        t = np.where(hit, a["t"], np.inf)
        img = pv.ImageData(dimensions=(w, h, 1))
        depth = np.ones(len(seg))
        if hit.any():
            depth[hit] = cam.depth_of_distance(o[hit], d[hit], t[hit])
        pos = a["position"].astype(np.float64) + self.sdf.origin if "position" in a else \
            o + np.where(hit, t, 0.0)[:, None] * d
        pos[~hit] = np.nan
        img.point_data["depth"] = depth.astype(np.float32)
        img.point_data["t"] = t.astype(np.float32)
        img.point_data["position"] = pos
        img.point_data["normal"] = np.where(hit[:, None], a["normal"], 0.0).astype(np.float32)
        img.point_data["segment"] = seg.astype(np.int32)
        img.point_data["mask"] = hit.astype(np.uint8)
        big = 1e37
        for key, tkey, pkey in (("dmin", "dmin_t", "dmin_position"),
                                ("contour_dmin", "contour_t", "contour_position")):
            valid = a[key] < big
            img.point_data[key] = np.where(valid, a[key], np.inf).astype(np.float32)
            tm = np.where(valid, a[tkey], np.inf)
            img.point_data[tkey] = tm.astype(np.float32)
            img.point_data[pkey] = o + np.where(valid, tm, np.nan)[:, None] * d
        img.point_data["steps"] = a["steps"].astype(np.int32)
        img.set_active_scalars("depth")
        return img

    def render(self, camera=None, size=(512, 512), *, colors=None,
               organ_color=(0.92, 0.76, 0.62), cut_color=(0.72, 0.42, 0.36),
               part_colors=((0.55, 0.1, 0.1),), outline=0.15,
               background=(255, 255, 255, 0)) -> np.ndarray:
        """Trace and shade the scene: headlight Lambert + Blinn-Phong, a colour per label,
        dark outlines where the part changes between neighbouring pixels (silhouettes,
        the rim of the cut, vessels entering the organ).

        Parameters
        ----------
        colors : (N, 3) array_like, optional
            RGB in [0, 1] per edge id (e.g. ``vesselvtk.render.shading.edge_colors``);
            default a light red.
        organ_color, cut_color : RGB in [0, 1]
        part_colors : sequence of RGB, cycled over the extra parts
        outline : float, default 0.15
            Brightness of the outlines (1: none).

        Returns
        -------
        (h, w, 4) uint8 ndarray, row 0 at the top (ready for a PNG).

        Examples
        --------
        >>> import vesselvtk as vv
        >>> tree = vv.VesselTree([[-5, 0, 0], [5, 0, 0]], [1.0, 1.0], [-1, 0])
        >>> vv.Scene(tree, resolution=32).render(size=(24, 16)).shape
        (16, 24, 4)
        """
        size = (int(size[0]), int(size[1]))
        cam = as_camera(camera, size) if camera is not None else self.default_camera(size)
        g = self.trace(cam, size)
        w, h = size
        seg = np.asarray(g.point_data["segment"]).astype(np.int64)
        hit = seg != -1
        n = np.asarray(g.point_data["normal"], np.float64)
        _, d = cam.rays()
        d = d.reshape(-1, 3)
        base = np.tile(np.array([0.85, 0.25, 0.2]), (len(seg), 1))
        if colors is not None:
            col = np.asarray(colors, np.float64)
            ok = (seg >= 0) & (seg < len(col))
            base[ok] = col[seg[ok]]
        base[seg == ORGAN_LABEL] = organ_color
        base[seg == CUT_LABEL] = cut_color
        for k in range(len(self.parts)):
            base[seg == PART_LABEL0 - k] = part_colors[k % len(part_colors)]
        ndl = np.abs(np.einsum("ij,ij->i", n, d))
        rgb = base * (0.3 + 0.65 * ndl)[:, None] + 0.25 * (ndl ** 32)[:, None]
        img = np.empty((len(seg), 4))
        img[:] = np.asarray(background, np.float64)
        img[hit, :3] = np.clip(rgb[hit], 0, 1) * 255.0
        img[hit, 3] = 255.0
        lab = np.where(seg >= 0, 0, seg).reshape(h, w)  # vessels one class: no seams
        edge = np.zeros((h, w), bool)
        edge[:, 1:] |= lab[:, 1:] != lab[:, :-1]
        edge[1:, :] |= lab[1:, :] != lab[:-1, :]
        out = img.reshape(h, w, 4)
        if outline < 1:
            out[edge, :3] = out[edge, :3] * outline if background[3] else \
                np.where(out[edge, 3:] > 0, out[edge, :3] * outline, 40.0)
            out[edge, 3] = 255.0
        return np.ascontiguousarray(out[::-1]).astype(np.uint8)

    def trace_reference(self, camera=None, size=(64, 64), *, eps=None, max_steps=1024):
        """The float64 numpy oracle of :meth:`trace`: the same sphere tracing of the same
        composed field (exact vessel distances by brute force, trilinear volumes), then the
        root refined by bisection. Returns ``(t, segment)`` per pixel (inf / -1 on misses).
        Slow: small images and trees only."""
        size = (int(size[0]), int(size[1]))
        cam = as_camera(camera, size) if camera is not None else self.default_camera(size)
        o, d, t0, t1 = self._rays(cam)
        eps = 1e-3 * self.sdf.voxel_diagonal if eps is None else float(eps)
        t = t0.copy()
        active = t0 < t1
        hit = np.zeros(len(o), bool)
        prev = t0.copy()
        for _ in range(max_steps):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            f = self.distance(o[idx] + t[idx, None] * d[idx])
            h = f < eps
            hit[idx[h]] = True
            active[idx[h]] = False
            go = idx[~h]
            prev[go] = t[go]
            t[go] += np.maximum(0.95 * f[~h], 0.2 * eps)
            active[go[t[go] > t1[go]]] = False
        # bisection between the last point outside and the hit
        idx = np.flatnonzero(hit & (t > t0))
        lo, hi = prev[idx].copy(), t[idx].copy()
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            f = self.distance(o[idx] + mid[:, None] * d[idx])
            inside = f <= 0
            hi = np.where(inside, mid, hi)
            lo = np.where(inside, lo, mid)
        t[idx] = np.where(self.distance(o[idx] + hi[:, None] * d[idx]) <= 0, hi, t[idx])
        t = np.where(hit, t, np.inf)
        seg = np.full(len(o), -1, np.int64)
        if hit.any():
            seg[hit] = self.label(o[hit] + t[hit, None] * d[hit])
        return t, seg

    def __repr__(self):
        parts = ["vessels"] + (["organ"] if self.organ is not None else []) + \
            ([repr(self.carve)] if self.carve is not None else []) + \
            [f"part {k}" for k in range(len(self.parts))]
        return f"Scene({', '.join(parts)}; grid {self.sdf.dims})"


class SceneTracer:
    """A :class:`Scene` traced on the device into persistent buffers, frame after frame:
    the S3 of :class:`vesselvtk.render.frame.FramePipeline` for a composite scene.

    The interface of :class:`vesselvtk.render.trace.Tracer`: :attr:`buffers` (``depth``
    (VTK z-buffer, 1 on misses), ``t``, ``position`` (the grid's local coordinates),
    ``normal``, ``segment`` (edge id, -2 organ, -3 cut face, -4 - i part i, -1 background),
    ``dmin``, ``dmin_t``, ``contour_dmin``, ``contour_t``, ``steps``), :attr:`camera_buffer`
    (the frame's :func:`vesselvtk.camera.camera_coefficients`), :meth:`run` (enqueue one
    frame, return its event), :meth:`read`, :meth:`gbuffer`, :attr:`runtime`. The volumes
    are uploaded once per scene; a frame uploads only the camera (128 bytes) and builds the
    rays, the box interval and the depth on the device (``trace_scene_frame`` in
    ``kernels/scene.cl``, the march of :meth:`Scene.trace`).

    Parameters
    ----------
    scene : Scene
    size : (w, h), default (512, 512)
    eps : float, optional
        Hit threshold (world units); default :attr:`Scene.hit_eps`, as :meth:`Scene.trace`.
    max_steps : int, default 1024
    solids_only : bool, default False
        Trace only the organ (carved) and the parts, not the vessels (the vessels then
        come from the fast vessel tracer: :class:`vesselvtk.render.trace.CompositeTracer`).

    Examples
    --------
    >>> import pyvista as pv
    >>> import vesselvtk as vv
    >>> from vesselvtk.scene import SceneTracer
    >>> tree = vv.VesselTree([[-8, 0, 0], [8, 0, 0]], [1.5, 1.0], [-1, 0])
    >>> scene = vv.Scene(tree, organ=pv.Icosphere(radius=6.0, nsub=3),
    ...                  carve=vv.carve.box((0, 10, -10, 10, -10, 10)), resolution=48)
    >>> cam = vv.camera.Camera(position=(30, -20, 10), focal_point=(0, 0, 0),
    ...                        view_up=(0, 0, 1), clipping_range=(1, 100), size=(48, 32))
    >>> tr = SceneTracer(scene, (48, 32))
    >>> ev = tr.run(cam)
    >>> sorted(set(tr.read(["segment"])["segment"].tolist()))
    [-3, -2, -1, 1]
    """

    FIELDS = (("depth", np.float32, 1), ("t", np.float32, 1), ("position", np.float32, 3),
              ("normal", np.float32, 3), ("segment", np.int32, 1), ("dmin", np.float32, 1),
              ("dmin_t", np.float32, 1), ("contour_dmin", np.float32, 1),
              ("contour_t", np.float32, 1), ("steps", np.int32, 1))

    def __init__(self, scene, size=(512, 512), *, eps=None, max_steps=1024,
                 solids_only=False):
        import pyopencl as cl

        if not isinstance(scene, Scene):
            raise TypeError(f"SceneTracer needs a vesselvtk.Scene, got {type(scene).__name__}")
        try:
            w, h = int(size[0]), int(size[1])
        except (TypeError, ValueError, IndexError) as err:
            raise ValueError(f"size must be (width, height), got {size!r}") from err
        if not (1 <= w <= 32768 and 1 <= h <= 32768):
            raise ValueError(f"a traced scene of {w} x {h} pixels: each side must be between "
                             f"1 and 32768")
        self.eps = scene.hit_eps if eps is None else float(eps)
        if not self.eps > 0:
            raise ValueError(f"eps must be positive, got {eps}")
        self.max_steps = int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.scene, self.sdf, self.size = scene, scene.sdf, (w, h)
        sdf = self.sdf
        sdf.finish()
        rt = self.runtime = sdf.runtime
        n = w * h
        rt.check_memory(f"a traced scene of {w} x {h} pixels", 56 * n, 16 * n,
                        hint="use a smaller size")
        opts = tuple(getattr(sdf, "kernel_options", ()))
        self.solids_only = bool(solids_only)
        self.program = rt.program("scene.cl", opts + (("-DVV_SOLIDS_ONLY",) if solids_only
                                                      else ()))
        self._kernel = rt.kernel(self.program, "trace_scene_frame")
        mf = cl.mem_flags
        self.buffers = {name: cl.Buffer(rt.context, mf.READ_WRITE | mf.ALLOC_HOST_PTR,
                                        np.dtype(dt).itemsize * k * n)
                        for name, dt, k in self.FIELDS}
        self._cam_host = np.zeros(32, np.float32)
        self._cam_buf = cl.Buffer(rt.context, mf.READ_ONLY, 32 * 4)
        self.camera_buffer = self._cam_buf
        self._args = scene._field_args()  # the volumes go up here, once
        self.camera = None
        self.last_event = None
        self._events = ()

    def run(self, camera, wait_for=None):
        """Enqueue one frame for ``camera`` (anything :func:`vesselvtk.camera.as_camera`
        takes); returns the kernel's event without waiting.

        Examples
        --------
        >>> ev = tr.run(cam)                                               # doctest: +SKIP
        """
        import pyopencl as cl

        from .camera import camera_coefficients

        cam = as_camera(camera, self.size)
        self.camera = cam
        self._cam_host[:] = camera_coefficients(cam, self.sdf.origin)
        q = self.runtime.queue
        up = cl.enqueue_copy(q, self._cam_buf, self._cam_host, is_blocking=False,
                             wait_for=wait_for)
        w, h = self.size
        b = self.buffers
        self.last_event = self._kernel(
            q, *nd_range((w, h), UNEVEN_LOCAL_SIZE), *self._args, np.int32(w), np.int32(h),
            self._cam_buf, np.float32(self.eps), np.int32(self.max_steps), b["depth"],
            *(b[k] for k in ("t", "position", "normal", "segment", "dmin", "dmin_t",
                             "contour_dmin", "contour_t", "steps")),
            wait_for=[up, self.sdf.done_event])
        self._events = (self.last_event,)
        return self.last_event

    def read(self, names=None) -> dict:
        """The last frame's buffers as numpy arrays (``(h*w,)`` or ``(h*w, 3)``);
        ``position`` in world coordinates (float64), NaN on background.

        Examples
        --------
        >>> tr.read(["segment"])["segment"].shape                         # doctest: +SKIP
        (1536,)
        """
        from .cl import read_buffers

        w, h = self.size
        want = None if names is None else set(names) | ({"segment"} if "position" in names
                                                         else set())
        out = read_buffers(self.runtime.queue, self.buffers, self.FIELDS, w * h, want,
                           [self.last_event])
        if "position" in out:
            pos = out["position"].astype(np.float64) + self.sdf.origin
            pos[out["segment"] == -1] = np.nan
            out["position"] = pos
        return out

    def gbuffer(self):
        """The last frame as the ``pyvista.ImageData`` G-buffer of :meth:`Scene.trace`
        (assembled on the host; ``depth`` the device's).

        Examples
        --------
        >>> g = tr.gbuffer(); g.dimensions                                 # doctest: +SKIP
        (48, 32, 1)
        """
        if self.camera is None:
            raise RuntimeError("SceneTracer.gbuffer: no frame yet; call run(camera) first")
        a = self.read()
        depth = a.pop("depth")
        a["position"] = a["position"] - self.sdf.origin
        o, d = self.camera.rays()
        img = self.scene._gbuffer(self.camera, o.reshape(-1, 3), d.reshape(-1, 3), a)
        img.point_data["depth"] = depth
        img.set_active_scalars("depth")
        return img

    @property
    def kernel_ms(self):
        """Kernel time of the last frame in ms (event profiling)."""
        from .cl import profile_ms
        return profile_ms(*self._events)


def expose(tree, organ, target, margin=15.0, **kwargs) -> Scene:
    """The organ carved open around a target (a tumour; of several connected pieces the
    largest) so that the vessels within ``margin`` of it show (seed Fig. 11 right): a
    ball around the target's centre whose
    radius reaches ``margin`` beyond the target and beyond the organ's nearest surface,
    the target drawn as a solid part. View it with :meth:`Scene.view_of` (the target's
    centre).

    Parameters
    ----------
    tree : VesselTree or SkeletonSDF
    organ, target : pyvista.PolyData (closed meshes)
    margin : float, default 15
    **kwargs : passed to :class:`Scene` (``resolution``, ``device``)

    Examples
    --------
    >>> import pyvista as pv
    >>> import vesselvtk as vv
    >>> from vesselvtk.scene import expose
    >>> tree = vv.VesselTree([[-8, 0, 0], [8, 0, 0]], [1.5, 1.0], [-1, 0])
    >>> s = expose(tree, pv.Icosphere(radius=9, nsub=3), pv.Icosphere(radius=2, nsub=2), 3.0,
    ...            resolution=32)
    >>> round(s.carve.radius, 1), s.labels["part 0"]
    (12.0, -4)
    """
    from .triangle_sdf import mesh_sdf_reference

    largest = target.connectivity(extraction_mode="largest")  # of several tumours, the largest
    pts = np.asarray(largest.points if largest.n_points else target.points, np.float64)
    centre = 0.5 * (pts.min(0) + pts.max(0))
    r_target = float(np.linalg.norm(pts - centre, axis=1).max())
    depth = float(abs(mesh_sdf_reference(organ, centre[None])[0]))
    radius = max(r_target, depth) + float(margin)
    return Scene(tree, organ=organ, carve=carve.sphere(centre, radius), parts=[target], **kwargs)


# --------------------------------------------------------------------------------------
# closest-segment transfer


def _edge_values(tree, values):
    """Per-node-indexed array (index = edge id) of the values to transfer, and its name."""
    n = len(tree.points)
    eids = np.asarray(tree.edge_ids)
    if isinstance(values, str):
        key = values.lower()
        par = np.asarray(tree.parents)
        if key == "radius":
            out = np.zeros(n)
            out[eids] = 0.5 * (np.asarray(tree.radii)[eids] + np.asarray(tree.radii)[par[eids]])
            return out, "radius"
        if key == "length":
            out = np.zeros(n)
            out[eids] = np.asarray(tree.edge_lengths)
            return out, "length"
        if key in ("segment", "id", "edge"):
            return np.arange(n, dtype=np.float64), "segment_id"
        data = getattr(tree, "point_data", {}) or {}
        if values in data:
            return np.asarray(data[values]), values
        raise ValueError(f"unknown value {values!r}: use 'radius', 'length', 'segment' or one "
                         f"of the tree's point data {sorted(data)}")
    arr = np.asarray(values)
    if len(arr) == n:
        return arr, "value"
    if len(arr) == len(eids):
        out = np.zeros((n,) + arr.shape[1:], arr.dtype)
        out[eids] = arr
        return out, "value"
    raise ValueError(f"values has {len(arr)} entries; expected one per node ({n}, indexed by "
                     f"edge id) or one per edge ({len(eids)}, in tree.edge_ids order)")


def transfer(mesh, tree, values=None, *, name=None, resolution=128):
    """Colour a surface by its nearest vessel (seed section 5, Fig. 11 left).

    Every point of ``mesh`` gets the id of its nearest vessel edge and the exact distance
    to that vessel's wall (:meth:`SkeletonSDF.closest_segment`), and optionally a value of
    that edge.

    Parameters
    ----------
    mesh : pyvista.DataSet
        Any points (a tumour surface, a grid); not modified.
    tree : VesselTree or SkeletonSDF
        A tree is built into a SkeletonSDF at ``resolution`` covering tree and mesh.
    values : str or array_like, optional
        ``"radius"`` (mean radius of the edge), ``"length"``, ``"segment"``, a key of the
        tree's ``point_data``, or an array with one value per node (indexed by edge id) or
        per edge (in ``tree.edge_ids`` order).
    name : str, optional
        Name of the transferred array (default: the value's name, or ``"value"``).

    Returns
    -------
    pyvista.DataSet
        A copy of ``mesh`` with point data ``segment`` (int32 edge id), ``distance``
        (float32, signed wall distance) and the transferred values.

    Examples
    --------
    >>> import pyvista as pv
    >>> import vesselvtk as vv
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0], [10, 10, 0]], [2.0, 1.0, 0.5], [-1, 0, 1])
    >>> out = vv.transfer(pv.PolyData([[5.0, 4.0, 0.0], [13.0, 9.0, 0.0]]), tree, "radius")
    >>> out.point_data["segment"].tolist(), out.point_data["radius"].round(2).tolist()
    ([1, 2], [1.5, 0.75])
    """
    mesh = as_dataset(mesh, "transfer", "a mesh (pyvista.DataSet or a VTK data set)")
    pts = as_points(np.asarray(mesh.points, np.float64).reshape(-1, 3),
                    "transfer: the mesh's points")
    if isinstance(tree, SkeletonSDF):
        sdf = tree
    else:
        tb = tree.surface_bounds if hasattr(tree, "surface_bounds") else tree.bounds
        b = _bounds_union(tb, mesh.bounds) if mesh.n_points else tb
        sdf = SkeletonSDF(tree, resolution=resolution, bounds=b, padding=1e-3)
    vals = None
    if values is not None:
        vals, vname = _edge_values(sdf.tree, values)
    out = mesh.copy()
    if mesh.n_points == 0:
        raise ValueError("transfer: the mesh has no points")
    ids, d = sdf.closest_segment(pts)
    out.point_data["segment"] = ids.astype(np.int32)
    out.point_data["distance"] = d.astype(np.float32)
    if vals is not None:
        out.point_data[name or vname] = vals[ids]
    return out
