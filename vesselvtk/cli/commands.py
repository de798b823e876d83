"""The ``vesselvtk`` commands ``info``, ``convert``, ``layout``, ``sdf``, ``compare`` and
``risk``: each handler takes the parsed arguments and returns the exit status 0, or raises
:class:`~vesselvtk.cli.common.UsageError` (or a library error) for bad input.

Examples
--------
>>> from vesselvtk.cli.main import main
>>> main(["info", "sample_trees/liver_portal.swc"])     # doctest: +SKIP
0
"""

from __future__ import annotations

from pathlib import Path

from .common import UsageError, check_finite, check_output, check_size, read_input, same_file

__all__ = ["cmd_info", "cmd_convert", "cmd_layout", "cmd_sdf", "cmd_compare", "cmd_risk"]


def cmd_info(args):
    if args.devices:
        from ..cl import list_devices

        for line in list_devices():
            print(line)
        if not args.file:
            return 0
    if not args.file:
        raise UsageError("info needs a FILE (or --devices)")
    import numpy as np

    tree = read_input(args.file, args)
    lo, hi = tree.points.min(axis=0), tree.points.max(axis=0)
    kinds = np.bincount(tree.kind, minlength=4)
    table = tree.branch_table()
    print(f"file       {args.file}")
    why = ""
    if not tree.is_binary:   # the paper's assumption: two children at most, one at the root
        most = int(np.argmax(tree.n_children))
        why = (f" (node {most} has {int(tree.n_children[most])} children)"
               if tree.n_children[most] > 2 else
               f" (the root has {int(tree.n_children[tree.root])} children, not 1)")
    print(f"nodes      {tree.n_nodes}   edges {tree.n_edges}   binary {tree.is_binary}{why}")
    print(f"kinds      root {kinds[0]}  regular {kinds[1]}  branch {kinds[2]}  leaf {kinds[3]}")
    print(f"bounds     x {lo[0]:.4g} .. {hi[0]:.4g}   y {lo[1]:.4g} .. {hi[1]:.4g}   "
          f"z {lo[2]:.4g} .. {hi[2]:.4g}")
    print(f"radius     {tree.radii.min():.4g} .. {tree.radii.max():.4g}   (mean {tree.radii.mean():.4g})")
    print(f"length     {tree.edge_lengths.sum():.6g} along all edges")
    if len(table["branch"]):
        tort = table["tortuosity"][np.isfinite(table["tortuosity"])]
        print(f"branches   {len(table['branch'])}   Strahler order up to {table['strahler'].max()}")
        print(f"  length   median {np.median(table['length']):.4g}   max {table['length'].max():.4g}")
        print(f"  radius   mean of branch means {table['mean_radius'].mean():.4g}   "
              f"smallest {table['min_radius'].min():.4g}")
        if tort.size:
            print(f"  tortuosity median {np.median(tort):.4g}   max {tort.max():.4g}")
    return 0


def cmd_convert(args):
    from .. import write_tree

    check_output(args.input, args.output, {".swc", ".vtp", ".vtk", ".json"})
    tree = read_input(args.input, args)
    write_tree(tree, args.output)
    print(f"wrote {args.output} ({tree.n_nodes} nodes, {tree.n_edges} edges)")
    return 0


def _layout(tree, args):
    from .. import layout_tree

    if args.weights == "distance":
        if args.point is None:
            raise UsageError("--weights distance needs --point X Y Z")
        return layout_tree(tree, weights="distance", reference_point=args.point)
    if args.point is not None:
        raise UsageError("--point only goes with --weights distance")
    return layout_tree(tree)


def cmd_layout(args):
    check_output(args.file, args.output, {".png", ".vtp", ".vtk"})
    tree = read_input(args.file, args)
    lay = _layout(tree, args)
    mode = "radial" if args.radial else "linear"
    if Path(args.output).suffix.lower() == ".png":
        from ..views import plot_layout

        plot_layout(lay, args.output, mode=mode, title=Path(args.file).name)
    else:
        lay.to_polydata(mode=mode).save(args.output)
    print(f"wrote {args.output} ({mode} layout of {len(lay.nodes)} reduced nodes)")
    return 0


def cmd_sdf(args):
    from .. import SkeletonSDF

    check_output(args.file, args.output, {".vti", ".zarr"})
    tree = read_input(args.file, args)
    if Path(args.output).suffix.lower() == ".zarr":
        return _sdf_zarr(tree, args)
    for option, value, default in (("--scheduler", args.scheduler, None),
                                   ("--brick", args.brick, 256), ("--workers", args.workers, 2)):
        if value != default:
            raise UsageError(f"{option} needs a .zarr output")
    kwargs = {"device": args.device}
    if args.spacing is not None:
        kwargs["spacing"] = args.spacing
    else:
        kwargs["resolution"] = args.resolution
    sdf = SkeletonSDF(tree, **kwargs)
    sdf.save(args.output)
    dims = sdf.out_dims    # (sdf.volume would copy the whole volume twice to say this)
    print(f"wrote {args.output} ({dims[0]} x {dims[1]} x {dims[2]} voxels, "
          f"spacing {sdf.spacing[0]:.4g})")
    return 0


def _sdf_zarr(tree, args):
    """``sdf -o OUT.zarr``: :func:`vesselvtk.distributed.build_sdf`, a bar over the bricks."""
    from ..distributed import build_sdf, resolution_spacing

    if args.scheduler is None and args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    spacing = args.spacing if args.spacing is not None else resolution_spacing(tree, args.resolution)
    client = None
    if args.scheduler is not None:
        from distributed import Client

        client = Client(args.scheduler)
    from tqdm import tqdm

    bars = []   # made at the first brick: build_sdf's argument errors come before any bar

    def progress(done, total):
        if not bars:
            bars.append(tqdm(total=total, unit="brick", desc="sdf bricks"))
        bars[0].update(done - bars[0].n)

    try:
        vol = build_sdf(tree, spacing=spacing, brick=args.brick, store=args.output,
                        client=client, n_workers=args.workers, progress=progress,
                        device=args.device)
    finally:
        for bar in bars:
            bar.close()
        if client is not None:
            client.close()
    nx, ny, nz = vol.dims
    print(f"wrote {args.output} ({nx} x {ny} x {nz} voxels, spacing {vol.spacing[0]:.4g}, "
          f"{len(vol.report)} bricks of {vol.brick}, {vol.levels} levels, {vol.seconds:.1f} s)")
    return 0


def cmd_compare(args):
    from .compare import compare_command

    if not Path(args.file).exists():
        raise UsageError(f"{args.file}: no such file")
    prefix = args.write
    if prefix is not None:
        for suffix in ("_convolution.vtp", "_sdf.vtp"):
            check_output(args.file, f"{prefix}{suffix}", {".vtp"})
    print(compare_command(args.file, resolution=args.resolution, spacing=args.spacing,
                          write_prefix=prefix, device=args.device))
    return 0


def cmd_risk(args):
    import numpy as np

    from ..analysis import at_risk, risk_polydata

    if not args.surface and args.path is None:
        raise UsageError("risk needs --surface FILE (a tumour; repeatable) and/or --path FILE")
    inputs = [args.file, *(args.surface or []), *([args.path] if args.path else []),
              *([args.organ] if args.organ else [])]
    for f in inputs[1:]:
        if not Path(f).exists():
            raise UsageError(f"{f}: no such file")
    if args.output is not None:
        check_output(inputs, args.output, {".csv", ".vtp"})
    check_finite(args, "margin", "path_margin", "path_radius", low=0.0)
    if args.top < 0:
        raise UsageError(f"--top must be >= 0, got {args.top}")
    if args.carve is not None:
        if args.organ is None or not args.surface:
            raise UsageError("--carve needs --organ FILE and --surface FILE")
        check_output(inputs, args.carve, {".png"})
        check_size(args.size)
    if args.transfer is not None:
        if not args.surface:
            raise UsageError("--transfer needs --surface FILE")
        check_output(inputs, args.transfer, {".vtp"})
    outputs = [o for o in (args.output, args.carve, args.transfer) if o is not None]
    for k, o in enumerate(outputs):
        if any(same_file(o, other) for other in outputs[k + 1:]):
            raise UsageError(f"output {o} is named twice")
    tree = read_input(args.file, args)
    kw = dict(surfaces=args.surface or [], path=args.path, path_radius=args.path_radius,
              margin=args.margin, path_margin=args.path_margin)
    table = at_risk(tree, **kw)
    edge = np.asarray(table["parent"]) >= 0  # the root's row is its sphere, inside edge 1's
    risk = np.asarray(table["at_risk"], bool) & edge
    surf = np.where(edge, np.asarray(table["surface"]), np.inf)
    path = np.where(edge, np.asarray(table["path"]), np.inf)
    rules = ([f"{args.margin:g} of a surface"] if args.surface else []) + \
        ([f"{args.path_margin:g} of the path"] if args.path else [])
    what = (["surface"] if args.surface else []) + (["path"] if args.path else [])
    col = {"surface": surf, "path": path}
    print(f"{int(risk.sum())} of {int(edge.sum())} edges at risk (wall within "
          f"{' or '.join(rules)}); nearest: "
          + ", ".join(f"{k} {col[k].min():.2f}" for k in what))
    order = np.argsort(np.minimum(surf - args.margin, path - args.path_margin))
    for e in order[:min(args.top, int(risk.sum()))]:
        print(f"  edge {e} (parent node {int(table['parent'][e])}, radius "
              f"{float(table['radius'][e]):.2f}): "
              + ", ".join(f"{k} {col[k][e]:.2f}" for k in what))
    if args.output is not None:
        if Path(args.output).suffix.lower() == ".vtp":
            risk_polydata(tree, **kw).save(args.output)
        else:
            cols = [k for k in table.keys()]
            data = np.column_stack([np.asarray(table[k], float) for k in cols])
            np.savetxt(args.output, data, delimiter=",", header=",".join(cols), comments="",
                       fmt="%.6g")
        print(f"wrote {args.output}")
    if args.transfer is not None or args.carve is not None:
        _risk_views(args, tree, risk)
    return 0


def _risk_views(args, tree, risk):
    """``risk --transfer`` (the surfaces coloured by their nearest vessel) and ``--carve``
    (the organ cut open within the margin of the surfaces, traced as a Scene)."""
    import numpy as np
    import pyvista as pv

    from ..io.surfaces import read_surface
    from ..triangle_sdf import MeshError
    from ..scene import expose, transfer
    from ..sdf import SkeletonSDF

    surfaces = [read_surface(f) for f in args.surface]
    merged = surfaces[0].merge(surfaces[1:]) if len(surfaces) > 1 else surfaces[0]
    merged = merged.extract_surface(algorithm="dataset_surface") if not isinstance(
        merged, pv.PolyData) else merged
    if args.transfer is not None:
        out = transfer(merged, tree, values="radius")
        out.save(args.transfer)
        seg = np.asarray(out.point_data["segment"])
        print(f"wrote {args.transfer}: {out.n_points} points, nearest of {len(np.unique(seg))} "
              f"edges, wall distance {float(np.min(out.point_data['distance'])):.2f} to "
              f"{float(np.max(out.point_data['distance'])):.2f}")
    if args.carve is not None:
        import matplotlib.image

        organ = read_surface(args.organ, "organ")
        try:
            sdf = SkeletonSDF(tree, resolution=192, bounds=organ.bounds, padding=4.0)
            scene = expose(sdf, organ, surfaces[0], args.margin)
        except MeshError as err:
            raise UsageError(str(err)) from err
        colors = np.tile(np.array([0.55, 0.7, 0.85]), (tree.n_nodes, 1))
        colors[np.asarray(risk, bool)] = (0.85, 0.1, 0.1)
        cam = scene.view_of(scene.carve.centre, tuple(args.size))
        matplotlib.image.imsave(args.carve, scene.render(cam, tuple(args.size), colors=colors))
        pieces = int(np.max(surfaces[0].connectivity()["RegionId"])) + 1   # expose() opens
        which = (f"the largest of the {pieces} pieces of " if pieces > 1 else "") + \
            str(args.surface[0])                                          # at the largest
        print(f"wrote {args.carve}: {args.organ} carved by a ball of radius "
              f"{scene.carve.radius:.1f} around {which}, {int(np.sum(risk))} edges "
              f"at risk in red")
