"""Compare vessel surface meshes with the exact sphere-cone union of their tree.

Used to put the SDF's zero level set (Lichtenberg et al., VCBM 2019) beside the convolution
surface of Oeltze & Preim (VisSym 2004; IEEE TMI 24(4), 2005), which is known for smooth
branchings and for the "irritating bulges" its kernels make where they blend.

* :func:`compare_surface`: distances of mesh vertices to the union (median, p95, max, mean of
  ``|d|`` and of ``d``), radius fidelity on straight parts, bulge height at bifurcations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import math

import numpy as np

from .geometry import union_distance

if TYPE_CHECKING:  # annotations only
    import pyvista as pv

    from .tree import VesselTree


__all__ = ["compare_surface", "straight_edges", "branch_nodes"]


def branch_nodes(tree):
    """Ids of the nodes with two or more children (bifurcations).

    Examples
    --------
    >>> import vesselvtk as vv
    >>> from vesselvtk.compare import branch_nodes
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 5], [3, 0, 9], [-3, 0, 9]], [1] * 4, [-1, 0, 1, 1])
    >>> branch_nodes(tree).tolist()
    [1]
    """
    par = np.asarray(tree.parents)
    nchild = np.bincount(par[par >= 0], minlength=len(par))
    return np.flatnonzero(nchild >= 2)


def straight_edges(tree, *, max_angle=20.0, clearance=3.0):
    """Edges on regular, nearly straight stretches away from branch nodes and ends.

    An edge ``e`` (``p -> e``) is kept when ``p`` and ``e`` each have exactly one child,
    ``p`` is not the root, the bends at ``p`` and ``e`` are below ``max_angle`` degrees and
    the edge's nodes are farther than ``clearance`` x the node radius (and than
    ``clearance`` x their own radius) from every branch node, leaf and the root.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(tree.points, np.float64)
    rad = np.asarray(tree.radii, np.float64)
    par = np.asarray(tree.parents)
    n = len(par)
    nchild = np.bincount(par[par >= 0], minlength=n)
    child_of = np.full(n, -1)
    single = np.flatnonzero(par >= 0)
    child_of[par[single]] = single  # the (any) child; only used where nchild == 1
    cand = np.flatnonzero((par >= 0) & (nchild == 1))
    cand = cand[(par[cand] >= 0)]
    cand = cand[(par[par[cand]] >= 0) & (nchild[par[cand]] == 1)]
    if cand.size == 0:
        return cand

    def unit(v):
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)

    e_dir = unit(pts[cand] - pts[par[cand]])
    up = unit(pts[par[cand]] - pts[par[par[cand]]])
    down = unit(pts[child_of[cand]] - pts[cand])
    cos_max = math.cos(math.radians(max_angle))
    ok = (np.sum(e_dir * up, axis=1) >= cos_max) & (np.sum(e_dir * down, axis=1) >= cos_max)
    special = np.flatnonzero((nchild != 1) | (par < 0))
    kd = cKDTree(pts[special])
    for node in (cand, par[cand]):
        dd, kk = kd.query(pts[node])
        ok &= dd > clearance * np.maximum(rad[special[kk]], rad[node])
        # a big branch node farther than its nearest special node may still be close
        near = kd.query_ball_point(pts[node], clearance * float(rad[special].max()))
        for i, lst in enumerate(near):
            if ok[i] and lst:
                lst = np.asarray(lst)
                if np.any(np.linalg.norm(pts[special[lst]] - pts[node[i]], axis=1)
                          <= clearance * rad[special[lst]]):
                    ok[i] = False
    return cand[ok]


def compare_surface(mesh: pv.PolyData, tree: VesselTree, *, bulge_radius: float = 3.0,
                    straight_kw: dict | None = None, min_radius: float = 0.0) -> dict[str, Any]:
    """Distances from a mesh to the exact sphere-cone union of ``tree``, and what they mean.

    Parameters
    ----------
    mesh : pyvista.PolyData
        A vessel surface (the SDF's zero level set, a convolution surface, VMTK tubes ...).
    tree : VesselTree
    bulge_radius : float, default 3.0
        Neighbourhood of a branch node, in units of its radius: vertices within
        ``bulge_radius * r`` of the node whose nearest edge is one of the node's edges.
    straight_kw : dict, optional
        Passed to :func:`straight_edges`.
    min_radius : float, default 0
        Radius fidelity only on straight edges whose smaller radius is at least this
        (e.g. 2 voxels: thinner vessels are not resolved by any grid surface).

    Returns
    -------
    dict
        Floats: ``n_vertices``; ``abs_median``, ``abs_p95``, ``abs_max``, ``abs_mean`` (of
        ``|d|``); ``signed_mean``, ``signed_median``, ``signed_min``, ``signed_max`` (of ``d``,
        positive outside the union); ``edges_covered`` (fraction of edges nearest to some
        vertex); ``radius_rel_error_mean`` (mean over straight edges of
        ``mean(rho) / mean(R) - 1``, ``rho`` the vertex distance from the axis, ``R`` the
        exact sphere-cone radius at the vertex's axial position, vertices on the middle half
        of the edge), ``radius_rel_error_abs_median``, ``radius_edges`` (count);
        ``bulge_max``, ``bulge_median``, ``bulge_mean``, ``bulge_rel_median``,
        ``bulge_rel_max`` (``max d`` near each branch node, absolute and over the node
        radius), ``bulge_nodes`` (nodes measured), ``cap_*`` likewise at leaves (signed
        minimum: a shortened end is negative). Arrays (not floats): ``distance`` and
        ``segment`` per vertex, ``bulge_node_ids`` / ``bulge_heights``, ``radius_edge_ids`` /
        ``radius_rel_errors``.

    Examples
    --------
    >>> import pyvista as pv, vesselvtk as vv
    >>> from vesselvtk.compare import compare_surface
    >>> tree = vv.VesselTree([[0, 0, 0], [0, 0, 10]], [1.0, 1.0], [-1, 0])
    >>> res = compare_surface(pv.Cylinder(radius=1.1, height=10, center=(0, 0, 5),
    ...                                   direction=(0, 0, 1)).triangulate(), tree)
    >>> round(res["signed_median"], 3)
    0.1
    """
    from .geometry import tree_segments

    pts = np.asarray(mesh.points, np.float64)
    nan = float("nan")
    out: dict[str, Any] = {"n_vertices": float(len(pts))}
    if len(pts) == 0:
        for k in ("abs_median", "abs_p95", "abs_max", "abs_mean", "signed_mean",
                  "signed_median", "signed_min", "signed_max", "edges_covered"):
            out[k] = nan
        return out
    d, seg = union_distance(tree, pts)
    ad = np.abs(d)
    out.update(abs_median=float(np.median(ad)), abs_p95=float(np.percentile(ad, 95)),
               abs_max=float(ad.max()), abs_mean=float(ad.mean()),
               signed_mean=float(d.mean()), signed_median=float(np.median(d)),
               signed_min=float(d.min()), signed_max=float(d.max()))
    pa, pb, ra, rb, ids = tree_segments(tree)
    out["edges_covered"] = float(np.isin(ids, seg).mean())

    # radius fidelity on straight parts
    kw = dict(straight_kw or {})
    st = straight_edges(tree, **kw)
    row = np.searchsorted(ids, seg)
    rel = np.zeros(0, np.float64)
    rel_ids = np.zeros(0, np.int64)
    if st.size:
        srow = np.searchsorted(ids, st)
        keep = np.minimum(ra[srow], rb[srow]) >= min_radius
        st, srow = st[keep], srow[keep]
        sel_mask = np.zeros(len(ids), bool)
        sel_mask[srow] = True
        vm = sel_mask[row]
        vi = np.flatnonzero(vm)
        r_ = row[vi]
        dvec = pb[r_] - pa[r_]
        s = np.linalg.norm(dvec, axis=1)
        e = dvec / s[:, None]
        w = pts[vi] - pa[r_]
        x = np.sum(w * e, axis=1)
        rho = np.linalg.norm(np.cross(w, e), axis=1)
        mid = (x >= 0.25 * s) & (x <= 0.75 * s)
        rd = ra[r_] - rb[r_]
        lt = np.sqrt(np.maximum(s * s - rd * rd, 1e-300))
        # side of the sphere-cone: (rd x + l rho)/s = ra  ->  rho = (ra s - rd x) / l
        rex = (ra[r_] * s - rd * x) / lt
        vi, r_, rho, rex = vi[mid], r_[mid], rho[mid], rex[mid]
        if len(vi):
            sum_rho = np.bincount(r_, rho, minlength=len(ids))
            sum_rex = np.bincount(r_, rex, minlength=len(ids))
            has = np.flatnonzero(np.bincount(r_, minlength=len(ids)) > 0)
            rel = sum_rho[has] / sum_rex[has] - 1.0
            rel_ids = ids[has]
    out["radius_edges"] = float(len(rel))
    out["radius_rel_error_mean"] = float(rel.mean()) if len(rel) else nan
    out["radius_rel_error_abs_median"] = float(np.median(np.abs(rel))) if len(rel) else nan
    out["radius_edge_ids"] = np.asarray(rel_ids, np.int64)
    out["radius_rel_errors"] = rel

    # bulges at branch nodes, caps at leaves
    pts_t = np.asarray(tree.points, np.float64)
    rad = np.asarray(tree.radii, np.float64)
    par = np.asarray(tree.parents)
    from scipy.spatial import cKDTree
    kd = cKDTree(pts)
    nchild = np.bincount(par[par >= 0], minlength=len(par))
    for kind, nodes, stat in (("bulge", branch_nodes(tree), np.max),
                              ("cap", np.flatnonzero((nchild == 0) & (par >= 0)), np.min)):
        heights, used = [], []
        for node in nodes:
            edges = set(np.flatnonzero(par == node).tolist())
            if par[node] >= 0:
                edges.add(int(node))
            near = kd.query_ball_point(pts_t[node], bulge_radius * max(rad[node], 1e-9))
            if not near:
                continue
            near = np.asarray(near)
            near = near[np.isin(seg[near], list(edges))]
            if len(near) == 0:
                continue
            heights.append(float(stat(d[near])))
            used.append(int(node))
        hh = np.asarray(heights)
        rr = rad[np.asarray(used, np.int64)] if used else np.zeros(0)
        rel_h = hh / np.maximum(rr, 1e-12)
        out[f"{kind}_nodes"] = float(len(hh))
        if kind == "bulge":
            out["bulge_max"] = float(hh.max()) if len(hh) else nan
            out["bulge_median"] = float(np.median(hh)) if len(hh) else nan
            out["bulge_mean"] = float(hh.mean()) if len(hh) else nan
            out["bulge_rel_median"] = float(np.median(rel_h)) if len(hh) else nan
            out["bulge_rel_max"] = float(rel_h.max()) if len(hh) else nan
        else:
            out["cap_min"] = float(hh.min()) if len(hh) else nan
            out["cap_median"] = float(np.median(hh)) if len(hh) else nan
            out["cap_rel_median"] = float(np.median(rel_h)) if len(hh) else nan
        out[f"{kind}_node_ids"] = np.asarray(used, np.int64)
        out[f"{kind}_heights"] = hh
    out["distance"] = d
    out["segment"] = seg
    return out
