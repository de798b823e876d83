"""The SDF volume of a tree too large for one machine: bricks on a Dask cluster, OME-Zarr out.

:func:`build_sdf` cuts the grid that ``SkeletonSDF(tree, spacing=spacing)`` chooses into
bricks of ``brick`` voxels per axis. The client sorts the segments into the bricks their
band reaches (a few numpy passes over the segments' boxes, no volume) and submits one task
per brick; the task builds the brick with the OpenCL S1 of :class:`vesselvtk.SkeletonSDF`
on its worker's device (``VESSELVTK_DEVICE`` there) and writes it, with every level of a
2x pyramid, straight into a Zarr store. The volume is never gathered on the client.

The store is an OME-Zarr image (NGFF 0.4, Zarr format 2, axes ``z, y, x`` in the tree's
units): the root is the multiscale image ``sdf`` (float32, datasets ``0``, ``1``, ...), and
``labels/segment`` is its label image (int32 edge ids, -1 where no edge is known), each
level a stride-2 subsample of the one above (exact SDF values at the coarser voxels; no
averaging of ids). Chunks are the bricks (``brick / 2**level`` at level ``level``), so the
tasks write disjoint chunks and a task that is run again (a worker lost) rewrites the same
bytes.

What a brick holds:

* by default (``exact``, taken while the whole tree's cell grid is small: 1/64 of the voxels),
  every brick with segments is built by its task from the whole tree on the global grid,
  refining only its own voxels (``SkeletonSDF(tree, reference_image=grid, extent=brick)``):
  it equals the single-machine volume bit for bit, far field included;
* with ``exact=False`` (a cell grid too large for a worker) a task gets only the segments
  whose band reaches its brick (plus ``halo`` voxels of context, built and cropped): the band
  has the exact union distance and nearest edge up to the float32 rounding of the brick's
  own origin (a few 1e-6 of the voxel size), the far field is a guaranteed lower bound
  computed from the brick's own segments and its border (lower than the single-machine
  bound near a brick border: safer, slower to trace);
* in both modes, a brick that no segment's band reaches is written as the far-field bound
  ``L + (distance to the brick's border)`` (``L``: distance from the brick's box to the
  nearest segment's box) without a kernel launch; ``segment`` there is that segment.

Examples
--------
>>> import vesselvtk as vv
>>> from vesselvtk.distributed import build_sdf
>>> tree = vv.samples.large_liver_tree(3000)                          # doctest: +SKIP
>>> vol = build_sdf(tree, spacing=1.0, brick=64, store="liver.zarr")  # doctest: +SKIP
>>> vol.to_dask().shape                                               # doctest: +SKIP
(126, 160, 208)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Callable, Optional

import numpy as np

from .geometry import segment_boxes, tree_segments
from .sdf import SkeletonSDF

__all__ = ["build_sdf", "DistributedSDF", "sdf_grid", "resolution_spacing", "assign_bricks",
           "BrickError"]


class BrickError(ValueError):
    """Bad arguments for a distributed build (brick size, spacing, store)."""


# the exact mode sends every task the whole tree and builds the whole cell grid (1/64 of
# the voxels): taken by default while that stays below this many bytes per task
EXACT_LIMIT = 1 << 30


# --------------------------------------------------------------------------------------
# the grid and the assignment of segments to bricks (client side, no volume)


def sdf_grid(tree, spacing) -> tuple:
    """The grid ``SkeletonSDF(tree, spacing=spacing)`` chooses: ``(origin, spacing, dims)``.

    :meth:`vesselvtk.SkeletonSDF.grid_of` (the same rules, nothing allocated).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.distributed import sdf_grid
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> origin, h, dims = sdf_grid(tree, 0.5)
    >>> dims
    (48, 21, 21)
    """
    h = np.broadcast_to(np.asarray(spacing, np.float64), (3,)).copy()
    if np.any(h <= 0) or not np.all(np.isfinite(h)):
        raise BrickError(f"spacing must be positive, got {spacing}")
    return SkeletonSDF.grid_of(tree, spacing=spacing)


def resolution_spacing(tree, resolution: int) -> float:
    """The voxel size ``SkeletonSDF(tree, resolution=resolution)`` uses (cubic voxels).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.distributed import resolution_spacing
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [2.0, 1.0], [-1, 0])
    >>> resolution_spacing(tree, 23)
    1.0
    """
    res = int(resolution)
    if res < 5 + 1:
        raise BrickError(f"resolution must be at least 6, got {resolution}")
    a, b, ra, rb, _ = tree_segments(tree)
    pts = np.concatenate([a, b])
    pad = 2.0 * float(max(ra.max(), rb.max()))
    emax = float((pts.max(axis=0) - pts.min(axis=0)).max()) + 2 * pad
    return emax / (res - 5) if emax > 0 else 1.0


def _thresholds(h):
    diag = float(np.sqrt(np.sum(np.asarray(h) ** 2)))
    T = (1.5 * diag + 2.0 * diag) * (1 + 1e-5) + 1e-4 * diag  # SkeletonSDF.list_threshold
    return diag, T


def assign_bricks(tree, origin, spacing, dims, brick, reach):
    """The edges whose sphere-cone box comes within ``reach`` of each brick.

    Parameters
    ----------
    tree : VesselTree
    origin, spacing, dims : the grid (see :func:`sdf_grid`)
    brick : int
        Voxels per brick edge.
    reach : float
        World distance from a brick's voxel box within which a segment's box must come.

    Returns
    -------
    counts : (nbz, nby, nbx) int64 ndarray
        Number of edges per brick (axis order z, y, x).
    lists : dict of (kz, ky, kx) -> (m,) int64 ndarray
        The edge ids of each brick that has any (ascending).

    Examples
    --------
    >>> import numpy as np, vesselvtk as vv
    >>> from vesselvtk.distributed import assign_bricks
    >>> tree = vv.VesselTree([[0, 0, 0], [10, 0, 0]], [1.0, 1.0], [-1, 0])
    >>> counts, lists = assign_bricks(tree, np.zeros(3) - 2, np.ones(3), (20, 8, 8), 8, 0.5)
    >>> counts.ravel().tolist(), lists[(0, 0, 1)].tolist()
    ([1, 1, 0], [1])
    """
    a, b, ra, rb, ids = tree_segments(tree)
    lo, hi = segment_boxes(a, b, ra, rb)
    h = np.asarray(spacing, np.float64)
    n = np.asarray(dims, np.int64)
    nb = -(-n // brick)
    # voxel index ranges the grown box touches, then brick ranges
    i0 = np.floor((lo - reach - origin) / h)
    i1 = np.ceil((hi + reach - origin) / h)
    k0 = np.clip(np.floor(i0 / brick), 0, nb - 1).astype(np.int64)
    k1 = np.clip(np.floor(i1 / brick), -1, nb - 1).astype(np.int64)
    k1 = np.where(i1 < 0, -1, k1)
    k0 = np.where(i0 > n - 1, nb, k0)
    cnt = np.maximum(k1 - k0 + 1, 0)
    total = cnt.prod(axis=1)
    seg = np.repeat(np.arange(len(ids)), total)
    if seg.size:
        start = np.zeros(len(ids) + 1, np.int64)
        np.cumsum(total, out=start[1:])
        r = np.arange(seg.size) - start[seg]
        cx, cy = cnt[seg, 0], cnt[seg, 1]
        bx = k0[seg, 0] + r % cx
        by = k0[seg, 1] + (r // cx) % cy
        bz = k0[seg, 2] + r // (cx * cy)
        flat = bx + nb[0] * (by + nb[1] * bz)
    else:
        flat = np.zeros(0, np.int64)
    counts = np.bincount(flat, minlength=int(nb.prod())).reshape(nb[2], nb[1], nb[0])
    order = np.argsort(flat, kind="stable")
    flat, seg = flat[order], seg[order]
    cuts = np.flatnonzero(np.r_[True, flat[1:] != flat[:-1]]) if flat.size else np.zeros(0, int)
    lists = {}
    for s, e in zip(cuts, np.r_[cuts[1:], flat.size].astype(np.int64)):
        f = int(flat[s])
        key = (f // (nb[0] * nb[1]), (f // nb[0]) % nb[1], f % nb[0])
        lists[tuple(int(v) for v in key)] = ids[seg[s:e]]
    return counts, lists


def _empty_brick_bound(lo_box, hi_box, seg_lo, seg_hi, ids):
    """Distance from a brick's box to the nearest segment box, and that segment's id."""
    gap = np.maximum(np.maximum(seg_lo - hi_box, lo_box - seg_hi), 0.0)
    d = np.sqrt(np.sum(gap * gap, axis=1))
    k = int(np.argmin(d))
    return float(d[k]), int(ids[k])


# --------------------------------------------------------------------------------------
# the worker side


def _pyramid_levels(dims, brick, levels):
    if levels is not None:
        return int(levels)
    k = 1
    while brick % (2 ** k) == 0 and brick // 2 ** k >= 8 and max(dims) / 2 ** k >= 32:
        k += 1
    return k


def _far_field_block(shape, start, h, L):
    """``L + distance to the brick's box border`` per voxel (z, y, x), float32. The box is
    the brick's voxels grown by half a voxel (its cells' boxes tile space)."""
    out = None
    for axis, (n, s) in enumerate(zip(shape, start)):
        idx = np.arange(n, dtype=np.float64)
        d = np.minimum(idx + 0.5, n - 0.5 - idx) * h[2 - axis]  # shape is (z, y, x)
        d = d.reshape([-1 if k == axis else 1 for k in range(3)])
        out = d if out is None else np.minimum(out, d)
    return np.broadcast_to(L + out, shape).astype(np.float32)


def _write_levels(root, key, block_sdf, block_seg, start, levels):
    import zarr

    grp = zarr.open_group(root, mode="r+")
    for lev in range(levels):
        f = 2 ** lev
        s = block_sdf[::f, ::f, ::f]
        g = block_seg[::f, ::f, ::f]
        z, y, x = (v // f for v in start)
        grp[f"{lev}"][z:z + s.shape[0], y:y + s.shape[1], x:x + s.shape[2]] = s
        grp[f"labels/segment/{lev}"][z:z + g.shape[0], y:y + g.shape[1], x:x + g.shape[2]] = g


def _build_brick(task, whole=None):
    """One brick: build (or fill) it, write every pyramid level. Returns a small report.
    ``whole``: the tree's (points, radii, parents) for the exact mode."""
    t0 = time.perf_counter()
    start = task["start"]  # (z, y, x) of the brick's first voxel
    shape = task["shape"]
    h = task["spacing"]
    origin = task["origin"]
    if task["edges"] is None:
        sdf = _far_field_block(shape, start, h, task["bound"])
        seg = np.full(shape, task["bound_edge"], np.int32)
        launched = False
        n_seg = 0
    elif whole is not None:
        # the whole tree on the global grid, refined only on this brick: the voxels of the
        # single-machine volume, bit for bit (SkeletonSDF(extent=...))
        import pyvista as pv

        grid = pv.ImageData(dimensions=task["dims"], spacing=tuple(h), origin=tuple(origin))
        z0, y0, x0 = start
        nz, ny, nx = shape
        sdf_obj = SkeletonSDF(SimpleNamespace(points=whole[0], radii=whole[1],
                                              parents=whole[2]),
                              reference_image=grid, device=task.get("device"),
                              extent=(x0, x0 + nx - 1, y0, y0 + ny - 1, z0, z0 + nz - 1))
        vol = sdf_obj.volume
        sdf = np.asarray(vol.point_data["sdf"]).reshape(shape)
        seg = np.asarray(vol.point_data["segment"]).reshape(shape)
        launched = True
        n_seg = len(task["edges"][4])
        del sdf_obj, vol
    else:
        a, b, ra, rb, edge_ids = task["edges"]
        m = len(edge_ids)
        # a forest of separate segments; node 2k+1 is edge k. One extra, unbinned segment
        # outside the grid tells SkeletonSDF that the surface leaves the brick (so its far
        # field is bounded by the brick border, as segments outside the brick may be near)
        hz0 = np.asarray(task["region_start"])[::-1]  # x, y, z
        hz1 = np.asarray(task["region_stop"])[::-1]
        lo = origin + hz0 * h
        hi = origin + (hz1 - 1) * h
        far = lo - (task["reach"] + 8.0 * float(np.sqrt(np.sum(h * h))))
        pts = np.empty((2 * m + 2, 3))
        pts[0:2 * m:2], pts[1:2 * m:2] = a, b
        pts[2 * m], pts[2 * m + 1] = far, far - h
        rad = np.empty(2 * m + 2)
        rad[0:2 * m:2], rad[1:2 * m:2] = ra, rb
        rad[2 * m:] = 0.01 * float(h.min())
        par = np.full(2 * m + 2, -1, np.int64)
        par[1::2] = np.arange(0, 2 * m + 2, 2)
        skel = SimpleNamespace(points=pts, radii=rad, parents=par)
        sdf_obj = SkeletonSDF(skel, bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]),
                              spacing=h, padding=0.0, device=task.get("device"))
        nd = sdf_obj.dims
        expect = tuple(int(v) for v in hz1 - hz0)
        if nd != expect:  # the brick's grid must be the global one's sub-box
            raise BrickError(f"brick grid {nd} differs from the region {expect}")
        vol = sdf_obj.volume
        s = np.asarray(vol.point_data["sdf"]).reshape(nd[2], nd[1], nd[0])
        g = np.asarray(vol.point_data["segment"]).reshape(nd[2], nd[1], nd[0])
        lut = np.full(2 * m + 3, -1, np.int32)
        lut[1:2 * m:2] = edge_ids
        g = lut[g]  # -1 stays -1 (lut[-1] is the extra slot)
        off = [st - rs for st, rs in zip(start, task["region_start"])]
        sl = tuple(slice(o, o + n) for o, n in zip(off, shape))
        sdf = np.ascontiguousarray(s[sl])
        seg = np.ascontiguousarray(g[sl])
        launched = True
        n_seg = m
        del sdf_obj, vol
    _write_levels(task["store"], task["key"], sdf, seg, start, task["levels"])
    return {"key": task["key"], "segments": n_seg, "kernel": launched,
            "seconds": time.perf_counter() - t0}


# --------------------------------------------------------------------------------------
# the store


def _ngff_multiscales(name, levels, h, origin, unit):
    datasets = []
    for lev in range(levels):
        f = 2 ** lev
        datasets.append({"path": str(lev), "coordinateTransformations": [
            {"type": "scale", "scale": [float(h[2] * f), float(h[1] * f), float(h[0] * f)]},
            {"type": "translation", "translation": [float(origin[2]), float(origin[1]),
                                                    float(origin[0])]}]})
    axes = [{"name": ax, "type": "space", **({"unit": unit} if unit else {})} for ax in "zyx"]
    return [{"version": "0.4", "name": name, "axes": axes, "datasets": datasets,
             "type": "subsample (stride 2)"}]


_V2_KEYS = {"name": "v2", "separator": "/"}  # NGFF 0.4: nested chunk keys


def _create_store(store, dims, brick, levels, h, origin, unit, meta):
    import zarr

    root = zarr.open_group(store, mode="w", zarr_format=2)
    shape0 = (dims[2], dims[1], dims[0])
    root.attrs.update({"multiscales": _ngff_multiscales("sdf", levels, h, origin, unit),
                       "vesselvtk": meta})
    labels = root.create_group("labels")
    labels.attrs["labels"] = ["segment"]
    lab = labels.create_group("segment")
    lab.attrs.update({"multiscales": _ngff_multiscales("segment", levels, h, origin, unit),
                      "image-label": {"version": "0.4", "source": {"image": "../../"}}})
    for lev in range(levels):
        f = 2 ** lev
        shape = tuple(-(-n // f) for n in shape0)
        chunks = (brick // f,) * 3
        root.create_array(str(lev), shape=shape, chunks=chunks, dtype="float32",
                          fill_value=float("nan"), chunk_key_encoding=_V2_KEYS)
        lab.create_array(str(lev), shape=shape, chunks=chunks, dtype="int32", fill_value=-1,
                         chunk_key_encoding=_V2_KEYS)
    return root


@dataclass
class DistributedSDF:
    """Handle of a volume built by :func:`build_sdf`: where it is and how to read it.

    Attributes
    ----------
    store : str
        The Zarr store (a path or URL).
    origin, spacing : (3,) float64 ndarray (x, y, z)
    dims : (nx, ny, nz)
    brick, levels : int
    report : list of dict
        Per brick: ``key`` (z, y, x brick index), ``segments``, ``kernel`` (whether a
        kernel ran), ``seconds`` (on the worker).
    seconds : float
        Wall time of the build on the client.
    """

    store: str
    origin: np.ndarray
    spacing: np.ndarray
    dims: tuple
    brick: int
    levels: int
    report: list = field(default_factory=list)
    seconds: float = 0.0

    @classmethod
    def open(cls, store) -> "DistributedSDF":
        """The handle of a store :func:`build_sdf` (or ``vesselvtk sdf -o OUT.zarr``) wrote,
        from its own metadata (``report`` empty, ``seconds`` 0).

        Examples
        --------
        >>> from vesselvtk.distributed import DistributedSDF
        >>> vol = DistributedSDF.open("liver.zarr")        # doctest: +SKIP
        >>> vol.region((-10, 10, -10, 10, -10, 10))        # doctest: +SKIP
        """
        import zarr

        try:
            attrs: dict[str, Any] = dict(zarr.open_group(str(store), mode="r").attrs)
            meta = attrs["vesselvtk"]
            levels = len(attrs["multiscales"][0]["datasets"])
        except (KeyError, IndexError, FileNotFoundError, ValueError) as err:
            raise ValueError(f"{store}: not a vesselvtk SDF store ({err!r})") from None
        return cls(store=str(store), origin=np.asarray(meta["origin"], np.float64),
                   spacing=np.asarray(meta["spacing"], np.float64),
                   dims=tuple(int(v) for v in meta["dims"]), brick=int(meta["brick"]),
                   levels=levels)

    def _component(self, name, level):
        if name not in ("sdf", "segment"):
            raise ValueError(f"name must be 'sdf' or 'segment', got {name!r}")
        if not 0 <= level < self.levels:
            raise ValueError(f"level must be in 0..{self.levels - 1}, got {level}")
        return str(level) if name == "sdf" else f"labels/segment/{level}"

    def to_dask(self, name: str = "sdf", level: int = 0):
        """The volume as a dask array in OME-Zarr axis order ``(z, y, x)``, chunked by brick.

        Examples
        --------
        >>> vol.to_dask("segment").max().compute()     # doctest: +SKIP
        """
        import dask.array as da

        return da.from_zarr(self.store, component=self._component(name, level))

    def region(self, bounds, level: int = 0):
        """A sub-box as a ``pyvista.ImageData`` (point data ``sdf`` and ``segment``).

        Parameters
        ----------
        bounds : (xmin, xmax, ymin, ymax, zmin, zmax)
            World box; the image holds the voxels of that level inside it (at least one
            per axis), read chunk by chunk from the store.

        Examples
        --------
        >>> img = vol.region((0, 20, 0, 20, 0, 20))    # doctest: +SKIP
        >>> img.contour([0.0], scalars="sdf")           # doctest: +SKIP
        """
        import pyvista as pv
        import zarr

        bb = np.asarray(bounds, np.float64).reshape(3, 2)
        if np.any(bb[:, 1] < bb[:, 0]) or not np.all(np.isfinite(bb)):
            raise ValueError(f"invalid bounds {tuple(bounds)}")
        f = 2 ** level
        h = self.spacing * f
        n = np.array([-(-d // f) for d in self.dims])
        i0 = np.clip(np.ceil((bb[:, 0] - self.origin) / h - 1e-9), 0, n - 1).astype(int)
        i1 = np.clip(np.floor((bb[:, 1] - self.origin) / h + 1e-9), 0, n - 1).astype(int)
        i1 = np.maximum(i1, i0)
        sl = tuple(slice(int(i0[k]), int(i1[k]) + 1) for k in (2, 1, 0))
        s = zarr.open_array(self.store, path=self._component("sdf", level), mode="r")[sl]
        g = zarr.open_array(self.store, path=self._component("segment", level), mode="r")[sl]
        img = pv.ImageData(dimensions=tuple(int(v) for v in i1 - i0 + 1), spacing=tuple(h),
                           origin=tuple(self.origin + i0 * h))
        img.point_data["sdf"] = np.ascontiguousarray(s).ravel()
        img.point_data["segment"] = np.ascontiguousarray(g).ravel()
        img.set_active_scalars("sdf")
        return img


def build_sdf(tree, *, spacing, brick: int = 256, store, client=None, halo: int = 8,
              levels: Optional[int] = None, unit: str = "millimeter", n_workers: int = 2,
              progress: Optional[Callable[[int, int], None]] = None,
              device: Optional[str] = None, exact: Optional[bool] = None) -> DistributedSDF:
    """Build the SDF volume of ``tree`` as bricks on a Dask cluster, into an OME-Zarr store.

    Parameters
    ----------
    tree : VesselTree (or anything with ``points``, ``radii``, ``parents``)
    spacing : float or (3,) floats
        Voxel size; the grid is the one ``SkeletonSDF(tree, spacing=spacing)`` chooses
        (:func:`sdf_grid`).
    brick : int, default 256
        Voxels per brick edge, a multiple of 16; the bricks at the far ends may be smaller
        (they need not divide the grid).
    store : str or path
        Where the Zarr store goes (a local path, or a URL that every worker can write).
        An existing store there is replaced.
    client : distributed.Client, optional
        The cluster; default a ``LocalCluster`` of ``n_workers`` single-threaded worker
        processes, closed at the end.
    halo : int, default 8
        Voxels of context built around each brick (and cropped): a better far-field bound
        near brick borders, at ``((brick + 2 halo) / brick)^3`` the voxel work.
    levels : int, optional
        Pyramid levels (default: halving while the brick stays >= 8 voxels and the volume
        >= 32 voxels).
    unit : str, default "millimeter"
        The OME-Zarr axis unit.
    progress : callable(done, total), optional
        Called on the client as each brick finishes (the CLI draws its bar with it).
    device : str, optional
        OpenCL device on the workers (default: their ``VESSELVTK_DEVICE`` / first GPU /
        the CPU).
    exact : bool, optional
        True: each brick with segments is built from the whole tree (scattered once to
        every worker) on the global grid, refining only its voxels
        (``SkeletonSDF(extent=...)``), so it equals the single-machine volume bit for bit,
        far field included; each task then holds the whole cell grid (1/64 of the voxels).
        False: each task gets only the segments whose band reaches its brick: the band is
        the same up to float32 rounding of the brick's own origin, the far field a lower
        bound. Default: exact while the whole cell grid and tree take under
        :data:`EXACT_LIMIT` bytes. Bricks that no band reaches are the far-field bound
        in both modes, without a kernel launch.

    Returns
    -------
    DistributedSDF

    Raises
    ------
    BrickError
        For a brick size that is not a positive multiple of 16, a negative halo or a bad
        spacing (before anything is submitted).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.distributed import build_sdf
    >>> tree = vv.samples.large_liver_tree(3000)                             # doctest: +SKIP
    >>> vol = build_sdf(tree, spacing=1.0, brick=64, store="/tmp/liver.zarr")  # doctest: +SKIP
    >>> vol.region((-10, 10, -10, 10, -10, 10)).dimensions                     # doctest: +SKIP
    (21, 21, 21)
    """
    brick = int(brick)
    if brick < 16 or brick % 16:
        raise BrickError(f"brick must be a positive multiple of 16 voxels, got {brick}")
    halo = int(halo)
    if halo < 0:
        raise BrickError(f"halo must be >= 0, got {halo}")
    if client is None and not int(n_workers) >= 1:
        raise BrickError(f"n_workers must be at least 1, got {n_workers}")
    if store is None:
        raise BrickError("build_sdf needs a store (a path or URL for the Zarr output)")
    t_start = time.perf_counter()
    origin, h, dims = sdf_grid(tree, spacing)
    if exact is None:  # the whole tree's cell grid per task: when it is small
        ncells = int(np.prod([-(-n // 4) for n in dims]))
        exact = 40 * ncells + 400 * len(tree.parents) < EXACT_LIMIT
    diag, T = _thresholds(h)
    # a segment matters to a brick when its surface comes within T of the brick's cell
    # boxes (half a voxel beyond the voxel box) grown by the halo: reach = T + margins
    reach = T + 2.0 * diag + halo * float(h.max())
    counts, lists = assign_bricks(tree, origin, h, dims, brick, reach)
    a, b, ra, rb, ids = tree_segments(tree)
    pos_of = np.full(int(ids.max()) + 1, -1, np.int64)
    pos_of[ids] = np.arange(len(ids))
    seg_lo, seg_hi = segment_boxes(a, b, ra, rb)
    nlev = _pyramid_levels(dims, brick, levels)
    store = str(store)
    meta = {"spacing": [float(v) for v in h], "origin": [float(v) for v in origin],
            "dims": list(dims), "brick": brick, "halo": halo,
            "segments": int(len(ids)), "source": "vesselvtk.distributed.build_sdf"}
    _create_store(store, dims, brick, nlev, h, origin, unit, meta)

    shape0 = (dims[2], dims[1], dims[0])
    tasks = []
    nbz, nby, nbx = counts.shape
    for kz in range(nbz):
        for ky in range(nby):
            for kx in range(nbx):
                key = (kz, ky, kx)
                start = (kz * brick, ky * brick, kx * brick)
                shape = tuple(min(brick, n - s) for n, s in zip(shape0, start))
                task = {"key": key, "start": start, "shape": shape, "spacing": h,
                        "origin": origin, "store": store, "levels": nlev, "reach": reach,
                        "device": device, "dims": dims}
                e = lists.get(key)
                if e is None:
                    lo_box = origin + np.array(start[::-1]) * h - 0.5 * h
                    hi_box = origin + (np.array(start[::-1]) + np.array(shape[::-1]) - 0.5) * h
                    L, edge = _empty_brick_bound(lo_box, hi_box, seg_lo, seg_hi, ids)
                    task.update(edges=None, bound=L, bound_edge=edge)
                else:
                    p = pos_of[e]
                    task["edges"] = (a[p], b[p], ra[p], rb[p], e)
                    rs = tuple(max(0, s - halo) for s in start)
                    re = tuple(min(n, s + sh + halo) for n, s, sh in zip(shape0, start, shape))
                    task.update(region_start=rs, region_stop=re)
                tasks.append(task)

    own = client is None
    cluster = None
    if own:
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        from distributed import as_completed

        whole = None
        if exact:
            whole = client.scatter((np.asarray(tree.points, np.float64),
                                    np.asarray(tree.radii, np.float64),
                                    np.asarray(tree.parents, np.int64)), broadcast=True)
        futures = [client.submit(_build_brick, t, whole, key=f"vv-brick-{store}-{t['key']}",
                                 pure=False, retries=2) for t in tasks]
        report = []
        for fut in as_completed(futures):
            report.append(fut.result())
            if progress is not None:
                progress(len(report), len(futures))
    finally:
        if cluster is not None:
            client.close()
            cluster.close()
    report.sort(key=lambda r: r["key"])
    return DistributedSDF(store=store, origin=origin, spacing=h, dims=dims, brick=brick,
                          levels=nlev, report=report, seconds=time.perf_counter() - t_start)
