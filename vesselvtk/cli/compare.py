"""``vesselvtk compare FILE``: the convolution surface and the SDF mesh against the exact
sphere-cone union, as a table (and the side-by-side picture of the gallery).

Examples
--------
>>> from vesselvtk.cli.compare import format_comparison
>>> print(format_comparison({"a": {"abs_median": 0.01}, "b": {"abs_median": 0.2}}))
metric (mm)       a       b
-----------  ------  ------
|d| median   0.0100  0.2000
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ..compare import branch_nodes, compare_surface
from ..convolution import convolution_surface
from ..geometry import label_points, tree_segments
from ..io import read_tree
from ..samples import liver_tree
from ..sdf import SkeletonSDF, sdf_mesh

__all__ = ["format_comparison", "compare_command", "plot_comparison"]


_ROWS = [
    ("n_vertices", "vertices", "{:.0f}"),
    ("time_ms", "time (ms)", "{:.1f}"),
    ("abs_median", "|d| median", "{:.4f}"),
    ("abs_mean", "|d| mean", "{:.4f}"),
    ("abs_p95", "|d| p95", "{:.4f}"),
    ("abs_max", "|d| max", "{:.4f}"),
    ("signed_mean", "d mean (signed)", "{:+.4f}"),
    ("signed_median", "d median (signed)", "{:+.4f}"),
    ("signed_min", "d min", "{:+.4f}"),
    ("signed_max", "d max", "{:+.4f}"),
    ("edges_covered", "edges covered", "{:.3f}"),
    ("radius_edges", "straight edges", "{:.0f}"),
    ("radius_rel_error_mean", "radius rel. error mean", "{:+.4f}"),
    ("radius_rel_error_abs_median", "radius |rel. error| median", "{:.4f}"),
    ("bulge_nodes", "branch nodes", "{:.0f}"),
    ("bulge_median", "bulge median", "{:+.4f}"),
    ("bulge_mean", "bulge mean", "{:+.4f}"),
    ("bulge_max", "bulge max", "{:+.4f}"),
    ("bulge_rel_median", "bulge / r median", "{:+.4f}"),
    ("bulge_rel_max", "bulge / r max", "{:+.4f}"),
    ("cap_nodes", "leaf ends", "{:.0f}"),
    ("cap_median", "cap (min d) median", "{:+.4f}"),
    ("cap_min", "cap (min d) min", "{:+.4f}"),
    ("cap_rel_median", "cap / r median", "{:+.4f}"),
]


def format_comparison(results, *, units="mm"):
    """A plain-text table of several :func:`compare_surface` results side by side.

    Parameters
    ----------
    results : dict[str, dict]
        Column name -> result dict. Rows are the known float keys present in any result
        (distances in the tree's ``units``); other float keys follow in alphabetical order.

    Examples
    --------
    >>> from vesselvtk.cli.compare import format_comparison
    >>> print(format_comparison({"a": {"abs_median": 0.01}, "b": {"abs_median": 0.2}}))
    metric (mm)       a       b
    -----------  ------  ------
    |d| median   0.0100  0.2000
    """
    names = list(results)
    known = {k for k, _, _ in _ROWS}
    rows = [(k, lab, fmt) for k, lab, fmt in _ROWS
            if any(k in r for r in results.values())]
    extra = sorted({k for r in results.values() for k, v in r.items()
                    if k not in known and isinstance(v, (float, int)) and not isinstance(v, bool)})
    rows += [(k, k, "{:.4g}") for k in extra]
    head = f"metric ({units})"
    table = []
    for k, lab, fmt in rows:
        cells = []
        for n in names:
            v = results[n].get(k)
            if v is None or (isinstance(v, float) and math.isnan(v)):
                cells.append("-")
            else:
                cells.append(fmt.format(float(v)))
        table.append((lab, cells))
    w0 = max([len(head)] + [len(lab) for lab, _ in table])
    ws = [max([len(n)] + [len(c[i]) for _, c in table]) for i, n in enumerate(names)]
    lines = ["  ".join([head.ljust(w0)] + [n.rjust(w) for n, w in zip(names, ws)]).rstrip(),
             "  ".join(["-" * w0] + ["-" * w for w in ws])]
    for lab, cells in table:
        lines.append("  ".join([lab.ljust(w0)] + [c.rjust(w) for c, w in zip(cells, ws)]))
    return "\n".join(lines)


def _thin_note(tree, h):
    """A line on the edges thinner than the voxel size ``h``, which neither mesh keeps whole
    (their coverage in the table), and the spacing that resolves them; '' when none is."""
    _, _, ra, rb, _ = tree_segments(tree)
    thin = int(np.sum(np.maximum(ra, rb) < h))
    if not thin:
        return ""
    return (f"\nthin vessels: {thin} of {ra.size} edges have a radius under the voxel size "
            f"{h:.3g} (down to {float(np.min(tree.radii)):.2g}), which the meshes may lose or break "
            f"them (edges covered); --spacing {float(np.min(tree.radii)):.2g} resolves them")


def compare_command(path, resolution=128, write_prefix=None, *, spacing=None, device=None):
    """``vesselvtk compare FILE``: the convolution surface and the SDF mesh against the union.

    Reads the tree, builds the convolution surface (:func:`vesselvtk.convolution_surface`)
    and the SDF's zero level set (:class:`vesselvtk.SkeletonSDF`,
    :func:`vesselvtk.sdf.sdf_mesh`) on grids of the same resolution, compares both
    with :func:`compare_surface` and returns the table of :func:`format_comparison`.

    Parameters
    ----------
    path : str or Path
        Any tree file :func:`vesselvtk.read_tree` reads.
    resolution : int, default 128
        Voxels along the longest axis (ignored when ``spacing`` is given).
    spacing : float, optional
        Voxel size instead of ``resolution``.
    write_prefix : str or Path, optional
        Also write ``<prefix>_convolution.vtp`` and ``<prefix>_sdf.vtp`` with point data
        ``error`` (signed distance to the union), ``segment`` and ``Radius``.

    Notes
    -----
    Radius fidelity is measured on straight edges with r >= 1.5 voxels.

    Returns
    -------
    str
        The table.
    """
    tree = read_tree(path)
    results, meshes = {}, {}
    tim = {}
    t0 = time.perf_counter()
    conv = convolution_surface(tree, resolution, spacing=spacing, device=device, timings=tim,
                               label=False)
    t1 = time.perf_counter()
    kw = {"spacing": spacing} if spacing is not None else {"resolution": resolution}
    sdf = SkeletonSDF(tree, device=device, **kw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        smesh = sdf_mesh(sdf)
    t2 = time.perf_counter()
    for w in caught:   # the vanished-edge warning is said below, for both meshes
        if "have no surface in the mesh" not in str(w.message):
            warnings.warn(w.message, w.category)
    h = float(np.max(sdf.spacing))
    for name, mesh, dt in (("convolution", conv, t1 - t0), ("sdf", smesh, t2 - t1)):
        # radius fidelity only where vessels are resolved (r >= 1.5 voxels)
        res = compare_surface(mesh, tree, min_radius=1.5 * h)
        res["time_ms"] = dt * 1e3
        results[name] = res
        meshes[name] = mesh
    text = format_comparison(results)
    text = (f"{path}: {tree.n_edges} edges, convolution grid {tim.get('dims')}, "
            f"SDF grid {tuple(sdf.dims)}, spacing {tim.get('spacing', float('nan')):.4g} / "
            f"{float(np.max(sdf.spacing)):.4g}\n" + text + _thin_note(tree, h))
    if write_prefix is not None:
        prefix = str(write_prefix)
        for name, mesh in meshes.items():
            res = results[name]
            mesh = mesh.copy()
            if "Radius" not in mesh.point_data:
                mesh.point_data["Radius"] = label_points(tree, mesh.points)[1].astype(np.float32)
            mesh.point_data["error"] = res["distance"].astype(np.float32)
            mesh.point_data["segment"] = res["segment"].astype(np.int32)
            mesh.set_active_scalars("error")
            out = f"{prefix}_{name}.vtp"
            mesh.save(out)
            text += f"\nwrote {out}"
    return text


def plot_comparison(filename=None, *, tree=None, centre_node=None, half_width=22.0,
                    spacing=0.3, clim=0.5, size=(1800, 850)):
    """Render the convolution surface and the SDF mesh of a piece of a tree side by side.

    Both meshes are built on the whole tree at ``spacing``, clipped to the cube of
    ``half_width`` around ``centre_node`` and coloured by their signed distance to the
    exact sphere-cone union (blue inside, red outside, +-``clim``). The default is the
    bifurcation-rich piece around node 27 of ``vesselvtk.samples.liver_tree(1000)`` (11
    branch nodes within 20 mm).

    Parameters
    ----------
    filename : str or Path, optional
        Write a PNG there (off-screen); else return the plotter.

    Examples
    --------
    >>> from vesselvtk.cli.compare import plot_comparison
    >>> plot_comparison("docs/gallery/convolution_vs_sdf.png")   # doctest: +SKIP
    """
    import pyvista as pv

    if tree is None:
        tree = liver_tree(n_edges=1000)
        centre_node = 27 if centre_node is None else centre_node
    if centre_node is None:
        bn = branch_nodes(tree)
        centre_node = int(bn[np.argmax(np.asarray(tree.radii)[bn])])
    c = np.asarray(tree.points[centre_node], np.float64)
    box = [c[0] - half_width, c[0] + half_width, c[1] - half_width, c[1] + half_width,
           c[2] - half_width, c[2] + half_width]
    meshes = {"convolution surface (Oeltze & Preim)": convolution_surface(tree, spacing=spacing),
              "SDF zero level set": sdf_mesh(SkeletonSDF(tree, spacing=spacing))}
    pl = pv.Plotter(shape=(1, 2), off_screen=filename is not None, window_size=list(size),
                    border=False)
    for i, (title, mesh) in enumerate(meshes.items()):
        res = compare_surface(mesh, tree)
        mesh = mesh.copy()
        mesh.point_data["error"] = res["distance"].astype(np.float32)
        piece = mesh.clip_box(box, invert=False).extract_surface(algorithm="dataset_surface")
        pl.subplot(0, i)
        pl.add_mesh(piece, scalars="error", cmap="coolwarm", clim=(-clim, clim),
                    smooth_shading=True, show_scalar_bar=False)
        pl.add_text(f"{title}", font_size=12, color="black", position="upper_left")
        pl.add_text(f"whole tree at {spacing} mm: distance to the union, median "
                    f"{res['abs_median']:.3f} mm, p95 {res['abs_p95']:.3f} mm; bulge at branch "
                    f"nodes median {res['bulge_median']:.2f} mm, max {res['bulge_max']:.2f} mm",
                    font_size=8, color="black", position="lower_left")
        pl.set_background("white")
    pl.add_scalar_bar("signed distance to the sphere-cone union (mm)", color="black",
                      position_x=0.25, width=0.5, fmt="%.2f", n_labels=5)
    pl.link_views()
    pl.camera_position = "xy"
    pl.camera.azimuth = 20
    pl.camera.elevation = 25
    pl.reset_camera()
    pl.camera.zoom(1.25)
    if filename is None:
        return pl
    pl.screenshot(str(filename))
    pl.close()
    return filename
