"""vesselvtk: exact distance fields, sphere tracing and 2D abstraction of vessel trees.

Implements "Distance Field Visualization and 2D Abstraction of Vessel Tree Structures
with on-the-fly Parameterization" (Lichtenberg, Krayer, Hansen, Müller, Lawonn;
VCBM 2019, DOI 10.2312/vcbm.20191251) on VTK/PyVista, with OpenCL kernels on PoCL.

``import vesselvtk`` is cheap: VTK, pyvista and OpenCL load on first use.

Examples
--------
>>> import vesselvtk as vv
>>> tree = vv.samples.liver_tree(n_edges=200)          # doctest: +SKIP
>>> lay = vv.layout_tree(tree)                         # doctest: +SKIP
"""

from __future__ import annotations

import importlib

from .errors import TreeError
from .tree import NodeKind, ReducedTree, VesselTree

__version__ = "0.1.0"

# public name -> module that defines it (imported on first access)
_LAZY = {
    "read_tree": "vesselvtk.io",
    "write_tree": "vesselvtk.io",
    "layout_tree": "vesselvtk.layout",
    "TreeLayout": "vesselvtk.layout",
    "exact_sdf": "vesselvtk.geometry",
    "SkeletonSDF": "vesselvtk.sdf",
    "VolumeTooLargeError": "vesselvtk.sdf",
    "samples": "vesselvtk.samples",
    "analysis": "vesselvtk.analysis",
    "at_risk": "vesselvtk.analysis",
    "convolution_surface": "vesselvtk.convolution",
    "pull_push": "vesselvtk.render.pyramid",
    "trace": "vesselvtk.render.trace",
    "Tracer": "vesselvtk.render.trace",
    "render_png": "vesselvtk.render.view3d",
    "TracedView": "vesselvtk.render.view3d",
    "FramePipeline": "vesselvtk.render.frame",
    "guiding_field": "vesselvtk.render.guiding",
    "GuidingField": "vesselvtk.render.guiding",
    "reconstruct_background": "vesselvtk.render.background",
    "layout_background": "vesselvtk.render.background",
    "ScreenSpaceParameterization": "vesselvtk.render.ssp",
    "parameterize": "vesselvtk.render.ssp",
    "compare_surface": "vesselvtk.compare",
    "mesh_sdf": "vesselvtk.triangle_sdf",
    "MeshSDF": "vesselvtk.triangle_sdf",
    "MeshError": "vesselvtk.triangle_sdf",
    "scene": "vesselvtk.scene",
    "Scene": "vesselvtk.scene",
    "expose": "vesselvtk.scene",
    "carve": "vesselvtk.scene",
    "transfer": "vesselvtk.scene",
    "sdf_union": "vesselvtk.scene",
    "sdf_intersection": "vesselvtk.scene",
    "sdf_difference": "vesselvtk.scene",
    "sdf_smooth_union": "vesselvtk.scene",
    "LinkedViews": "vesselvtk.views",
}

_LAZY["distributed"] = "vesselvtk.distributed"  # issue 15: the SDF as Dask bricks (a module)
_MODULES = {"samples", "analysis", "distributed", "scene"}  # names that are modules, not objects inside them

__all__ = ["TreeError", "VesselTree", "NodeKind", "ReducedTree", "__version__", *_LAZY]


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vesselvtk' has no attribute {name!r}")
    mod = importlib.import_module(module)
    value = mod if name in _MODULES else getattr(mod, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
