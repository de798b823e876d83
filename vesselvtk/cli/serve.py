"""``vesselvtk serve``: the linked 2D/3D views as a web page, a trame app (see
:mod:`vesselvtk.app`).

Examples
--------
.. code-block:: console

   $ vesselvtk serve                                   # the shipped liver scene
   $ vesselvtk serve tree.swc --surface tumour.vtp --path needle.vtp --port 8081
"""

from __future__ import annotations

import sys
from pathlib import Path

from .common import UsageError, check_size

__all__ = ["add_serve_command", "cmd_serve"]


def add_serve_command(sub):
    """Register ``serve`` on the ``vesselvtk`` sub-parsers."""
    p = sub.add_parser("serve", help="the linked 2D + 3D views as a web page",
                       description="serve the linked 2D graph + 3D view of a tree (default: "
                       "the shipped liver scene) to web browsers: picking in both views, "
                       "pattern / colour / layout / risk threshold controls, file upload; "
                       "each tab keeps its own view in its URL")
    p.set_defaults(func=cmd_serve)
    p.add_argument("file", nargs="?", help="tree file (.swc .vtp .vtk .tre .json)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port (8080)")
    p.add_argument("--surface", action="append", metavar="FILE",
                   help="a tumour surface of FILE (repeat for several)")
    p.add_argument("--path", metavar="FILE", help="the access path of FILE (a polyline)")
    p.add_argument("--size", type=int, default=512, help="pixels of each view (512)")
    p.add_argument("--resolution", type=int, default=128,
                   help="SDF voxels along the longest axis (128)")


def cmd_serve(args):
    try:
        import trame.app  # noqa: F401  (the web app is a trame app)

        from ..app import VesselApp
    except ImportError as err:  # pragma: no cover - trame missing
        raise UsageError(f"the web app needs trame (pip install 'vesselvtk[app]'): {err}")
    if args.file is None and (args.surface or args.path):
        raise UsageError("--surface and --path need a FILE (the sample has its own)")
    if not 0 < int(args.port) < 65536:
        raise UsageError(f"--port must be in 1..65535, got {args.port}")
    check_size(int(args.size), low=64)
    for f in [args.file, *(args.surface or []), args.path]:
        if f is not None and not Path(f).is_file():
            raise UsageError(f"{f}: no such file")
    from ..app.launch import check_port

    try:  # before the scene is built (a minute for a big tree), not after
        check_port(args.host, args.port)
    except OSError as err:
        raise UsageError(f"cannot listen on {args.host}:{args.port}: {err}") from None
    app = VesselApp(args.file, surfaces=args.surface or (), path=args.path, size=args.size,
                    resolution=args.resolution)
    print(f"vesselvtk serve: opening {app.default_key} ...", flush=True)
    app.warm()

    def ready(url):
        print(f"vesselvtk serve: {url} (Ctrl+C stops)", flush=True)

    try:
        app.run(args.host, args.port, ready=ready)
    except KeyboardInterrupt:
        print("vesselvtk serve: stopped", file=sys.stderr)
    except OSError as err:
        raise UsageError(f"cannot listen on {args.host}:{args.port}: {err}")
    return 0
