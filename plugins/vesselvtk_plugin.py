"""ParaView plugin for vesselvtk: read vessel trees; build their exact distance field (by
extent, so that ``mpirun -np N pvbatch`` builds one piece a rank), its zero surface, the
convolution surface, the 2D layout, a branch table and the wall distances to a tumour.

Start ParaView with ``vesselvtk paraview [pvpython|pvbatch|paraview]`` (see
``vesselvtk/cli/paraview.py``): it prepares what ParaView's Python lacks (pyvista for its
VTK, pyopencl, PoCL) in the user's cache, puts this plugin on ``PV_PLUGIN_PATH`` and its
proxies are then in ``paraview.simple`` (``VesselTreeReader``, ``VesselSDF``...). Loading
the file by hand (Tools > Manage Plugins, or ``LoadPlugin(path, remote=False,
ns=globals())``) works where ParaView's Python can import vesselvtk and, on ParaView 5.11
with Python 3.11, where ``inspect.getargspec`` exists before ParaView reads any Python
plugin (ParaView's own loader imports it; the launcher's ``sitecustomize.py`` provides it).

The plugin itself, when it runs inside ParaView:

* puts ``$VESSELVTK_PARAVIEW_SITE`` (set by the launcher) or the plugin's source tree on
  ``sys.path`` if vesselvtk is not importable yet;
* imports pyopencl with ``RTLD_DEEPBIND``, so that it uses the OpenCL ICD loader of its
  own wheel, which finds the PoCL beside it (ParaView's executables link the system's
  loader, which read its vendor list at start-up: see :func:`_import_pyopencl`);
* keeps ParaView's output window when pyvista is imported (pyvista redirects VTK's output
  window to Python logging on import, which hides every message and even ``print`` in
  pvpython);
* reports bad input (a malformed file, an empty input, bad parameters) as one error line
  in ParaView's output window, naming the filter, and produces no output.

Every class is a plain ``VTKPythonAlgorithmBase`` algorithm, so the same filters also run in
a VTK pipeline without ParaView (the ParaView decorators are then no-ops):

>>> import importlib.util
>>> spec = importlib.util.spec_from_file_location("vp", "plugins/vesselvtk_plugin.py")
>>> vp = importlib.util.module_from_spec(spec); spec.loader.exec_module(vp)  # doctest: +SKIP
>>> r = vp.VesselTreeReader(); r.SetFileName("sample_trees/liver_portal.swc")  # doctest: +SKIP
>>> r.Update(); r.GetOutputDataObject(0).GetNumberOfLines()                   # doctest: +SKIP
1000

Filters (the names ParaView shows, under the "vesselvtk" category):

* "Vessel Tree Reader" (.swc .tre .json .vtp: VMTK centerlines are merged into one tree):
  lines, point data ``Radius``, cell data ``segment``.
* "Vessel SDF" (Resolution or Spacing, Padding, Device): the signed distance volume,
  point arrays ``sdf`` and ``segment``. RequestInformation announces the whole extent;
  RequestData returns the requested extent (with the ghost layers asked for).
* "Vessel Surface" (the zero level set), "Vessel Convolution Surface" (Oeltze & Preim),
  "Vessel Layout" (the 2D graph of Algorithm 1, linear or radial, weights), "Vessel Risk"
  (input 1 a tumour surface: per-edge ``surface`` and ``at_risk`` within Margin), "Vessel
  Branch Table" (a vtkTable, one row a branch), "Vessel Mesh SDF" (the distance volume of a
  closed surface: an organ, a tumour) and "Vessel Carve" (an organ's distance volume minus a
  ball of Radius around Centre: contour it at 0 for the cut organ).

Under MPI the tree filters need the whole tree: they ask their inputs for piece 0 of 1 on
every rank and produce their output on the first piece only (empty elsewhere), so nothing
is drawn or written twice; Vessel SDF gives every rank its own extent.
"""

import functools
import importlib.util
import inspect
import os
import sys
from pathlib import Path

if not hasattr(inspect, "getargspec"):  # Debian's ParaView 5.11 on Python 3.11
    inspect.getargspec = inspect.getfullargspec

from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase  # noqa: E402
from vtkmodules.vtkCommonCore import vtkOutputWindow  # noqa: E402

try:
    from paraview.util.vtkAlgorithm import smdomain, smhint, smproperty, smproxy  # noqa: E402
    IN_PARAVIEW = True
except ImportError:  # plain VTK: the decorators do nothing
    IN_PARAVIEW = False

    class _NoOp:
        def __getattr__(self, name):
            def factory(*args, **kwargs):
                return lambda f: f
            return factory

    smproxy = smproperty = smdomain = smhint = _NoOp()

paraview_plugin_name = "vesselvtk"
paraview_plugin_version = "0.2"


# -- environment (only inside ParaView) -------------------------------------------------------
def _ensure_importable():
    """vesselvtk on sys.path: the launcher's folder, else this plugin's source tree."""
    if importlib.util.find_spec("vesselvtk") is not None:
        return
    for cand in (os.environ.get("VESSELVTK_PARAVIEW_SITE"), str(Path(__file__).resolve().parents[1])):
        if cand and (Path(cand) / "vesselvtk" / "__init__.py").is_file() and cand not in sys.path:
            sys.path.insert(0, cand)
            importlib.invalidate_caches()
            return


def _import_pyopencl():
    """Import pyopencl so that it talks to the OpenCL ICD loader bundled in its wheel
    (``pyopencl/.libs``, which finds the PoCL next to it and the system's ICDs), not to the
    system's ``libOpenCL.so.1`` that ParaView's executables link: that one read its
    (empty) vendor list when ParaView started, so neither the ICD there nor an
    ``OCL_ICD_VENDORS`` set now would be seen (``LD_LIBRARY_PATH`` / ``OCL_ICD_VENDORS``
    would have to be set before ParaView starts). ``RTLD_DEEPBIND`` makes pyopencl's
    extension resolve its OpenCL calls in its own dependencies first."""
    if "pyopencl" in sys.modules or importlib.util.find_spec("pyopencl") is None:
        return
    flags = sys.getdlopenflags()
    sys.setdlopenflags(flags | getattr(os, "RTLD_DEEPBIND", 0))
    try:
        import pyopencl  # noqa: F401
    finally:
        sys.setdlopenflags(flags)


if IN_PARAVIEW:
    _ensure_importable()


def _vv():
    """The vesselvtk package, imported with pyvista so that ParaView keeps its output
    window (pyvista's import sends VTK's messages to Python logging)."""
    if IN_PARAVIEW:
        _import_pyopencl()
    if "pyvista" not in sys.modules and IN_PARAVIEW:
        window = vtkOutputWindow.GetInstance()
        import pyvista  # noqa: F401
        vtkOutputWindow.SetInstance(window)
    import vesselvtk

    return vesselvtk


def _report(text):
    """One error line in ParaView's output window (stderr in pvpython / pvbatch)."""
    vtkOutputWindow.GetInstance().DisplayErrorText(text + "\n")


def _guarded(method):
    """A pipeline pass that reports a bad input as one line naming the filter (and keeps it
    in ``error_message``) instead of a traceback; the pass then fails (returns 0)."""
    @functools.wraps(method)
    def run(self, request, inInfo, outInfo):
        try:
            self.error_message = None
            return method(self, request, inInfo, outInfo)
        except (ValueError, RuntimeError, OSError, MemoryError, KeyError, TypeError) as err:
            self.error_message = f"{self.label}: {err}"
            _report(self.error_message)
            return 0
    return run


def _sddp():
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline

    return vtkStreamingDemandDrivenPipeline


def _tree(poly):
    """A VesselTree from the input polydata (lines + a radius array)."""
    vv = _vv()
    if poly is None or poly.GetNumberOfPoints() == 0:
        raise ValueError("the input tree has no points")
    return vv.VesselTree.from_polydata(poly)


class _Algorithm(VTKPythonAlgorithmBase):
    """What every filter here shares: property setters, whole inputs, the data out."""

    label = "vesselvtk"
    error_message = None

    def _set(self, name, value):
        if getattr(self, name, None) != value:
            setattr(self, name, value)
            self.Modified()

    @staticmethod
    def _input(inInfo, port=0):
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        return vtkPolyData.GetData(inInfo[port], 0)

    def RequestUpdateExtent(self, request, inInfo, outInfo):
        # the whole tree (and the whole tumour surface) on every rank
        sddp = _sddp()
        for port in range(self.GetNumberOfInputPorts()):
            for k in range(inInfo[port].GetNumberOfInformationObjects()):
                info = inInfo[port].GetInformationObject(k)
                info.Set(sddp.UPDATE_PIECE_NUMBER(), 0)
                info.Set(sddp.UPDATE_NUMBER_OF_PIECES(), 1)
                info.Set(sddp.UPDATE_NUMBER_OF_GHOST_LEVELS(), 0)
        return 1

    @staticmethod
    def _first_piece(outInfo):
        info = outInfo.GetInformationObject(0)
        sddp = _sddp()
        return (not info.Has(sddp.UPDATE_PIECE_NUMBER())
                or info.Get(sddp.UPDATE_PIECE_NUMBER()) <= 0)

    def _output(self, outInfo, data):
        self.GetOutputData(outInfo, 0).ShallowCopy(data)
        return 1


def _grid_properties(device=True):
    """Class decorator (put it below the ParaView decorators, so it runs first): the
    Resolution and Spacing (and Device) properties every volume-building filter has.
    ParaView reads the properties of the decorated class itself, not of its bases."""

    @smproperty.intvector(name="Resolution", default_values=128)
    @smdomain.intrange(min=8, max=1024)
    def SetResolution(self, n):
        """Voxels along the longest axis (when Spacing is 0)."""
        self._set("_resolution", int(n))

    @smproperty.doublevector(name="Spacing", default_values=0.0)
    @smdomain.doublerange(min=0.0, max=100.0)
    def SetSpacing(self, h):
        """Voxel size in data units; 0 uses Resolution."""
        self._set("_spacing", float(h))

    @smproperty.stringvector(name="Device", default_values="")
    def SetDevice(self, d):
        """OpenCL device (a substring of its platform or name); empty: the default."""
        self._set("_device", str(d or ""))

    def add(cls):
        cls.SetResolution, cls.SetSpacing = SetResolution, SetSpacing
        if device:
            cls.SetDevice = SetDevice
        return cls
    return add


def _grid_kwargs(resolution, spacing, padding, device):
    kw = {"resolution": int(resolution)}
    if spacing > 0:
        kw["spacing"] = float(spacing)
    if padding >= 0:
        kw["padding"] = float(padding)
    if device:
        kw["device"] = device
    return kw


@smproxy.reader(name="VesselTreeReader", label="Vessel Tree Reader",
                extensions="swc tre json vtp", file_description="Vessel tree (vesselvtk)")
class VesselTreeReader(_Algorithm):
    """SWC, TubeTK .tre, vesselvtk JSON or VTP centerlines (VMTK's overlapping centerlines
    are merged) to polydata: one line a vessel edge, point data ``Radius``, cell data
    ``segment``; a bad file gives a message naming its line."""

    label = "Vessel Tree Reader"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=0, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._filename = None

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions="swc tre json vtp", file_description="Vessel tree")
    def SetFileName(self, name):
        self._set("_filename", name)

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        if not self._filename:
            raise ValueError("no file name")
        # without CAN_HANDLE_PIECE_REQUEST the executive runs this for piece 0 only
        return self._output(outInfo, _vv().read_tree(self._filename).to_polydata())


@smproxy.filter(name="VesselSDF", label="Vessel SDF")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=True)
class VesselSDF(_Algorithm):
    """The exact signed distance volume of the tree (vesselvtk.SkeletonSDF, OpenCL): point
    arrays ``sdf`` (negative inside) and ``segment`` (nearest edge id). Streams by extent:
    RequestInformation announces the whole extent of the grid, RequestData returns the
    requested extent only (plus the ghost layers asked for, marked in ``vtkGhostType``),
    built by ``SkeletonSDF(extent=...)``: each MPI rank computes just its piece."""

    label = "Vessel SDF"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkImageData")
        self._resolution, self._spacing, self._padding, self._device = 128, 0.0, -1.0, ""
        self._key = None
        self._sdf = None
        self.last_extent = None

    @smproperty.doublevector(name="Padding", default_values=-1.0)
    @smdomain.doublerange(min=-1.0, max=100.0)
    def SetPadding(self, p):
        """Margin around the tree; -1 is the default (twice the largest radius)."""
        self._set("_padding", float(p))

    def _grid(self, inInfo):
        """The grid for the current input and properties (cached, nothing built): a dict
        with the tree, ``dims``, ``origin``, ``spacing`` and the SkeletonSDF keywords."""
        poly = self._input(inInfo)
        key = (poly.GetMTime() if poly is not None else None, self._resolution,
               self._spacing, self._padding, self._device)
        if self._sdf is None or key != self._key:
            tree = _tree(poly)
            kw = _grid_kwargs(self._resolution, self._spacing, self._padding, self._device)
            grid_kw = {k: v for k, v in kw.items() if k != "device"}
            origin, spacing, dims = _vv().SkeletonSDF.grid_of(tree, **grid_kw)
            self._sdf = {"tree": tree, "kw": kw, "dims": dims, "origin": tuple(origin),
                         "spacing": tuple(spacing)}
            self._key = key
        return self._sdf

    def _piece(self, grid, ext):
        """The (nz, ny, nx) arrays ``sdf`` and ``segment`` of the voxels of ``ext`` only
        (``SkeletonSDF(extent=...)``: the same voxels as the whole build, bit for bit)."""
        import numpy as np

        sdf = _vv().SkeletonSDF(grid["tree"], extent=ext, **grid["kw"])
        nx, ny, nz = sdf.out_dims
        vol = sdf.volume
        return {name: np.asarray(vol.point_data[name]).reshape(nz, ny, nx)
                for name in ("sdf", "segment")}

    @_guarded
    def RequestInformation(self, request, inInfo, outInfo):
        # the grid follows the tree: bring the (whole) input up to date first
        from vtkmodules.vtkCommonDataModel import vtkDataObject
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        sddp = _sddp()
        self.GetInputAlgorithm(0, 0).UpdatePiece(0, 1, 0)
        sdf = self._grid(inInfo)
        nx, ny, nz = sdf["dims"]
        info = outInfo.GetInformationObject(0)
        info.Set(sddp.WHOLE_EXTENT(), 0, nx - 1, 0, ny - 1, 0, nz - 1)
        info.Set(vtkDataObject.ORIGIN(), *sdf["origin"])
        info.Set(vtkDataObject.SPACING(), *sdf["spacing"])
        info.Set(vtkAlgorithm.CAN_PRODUCE_SUB_EXTENT(), 1)
        return 1

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        import numpy as np
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonDataModel import vtkImageData

        sddp = _sddp()
        sdf = self._grid(inInfo)
        nx, ny, nz = sdf["dims"]
        whole = (0, nx - 1, 0, ny - 1, 0, nz - 1)
        info = outInfo.GetInformationObject(0)
        ext = tuple(info.Get(sddp.UPDATE_EXTENT())) if info.Has(sddp.UPDATE_EXTENT()) else whole
        ext = tuple(max(ext[2 * a], 0) if b == 0 else min(ext[2 * a + 1], whole[2 * a + 1])
                    for a in range(3) for b in range(2))
        self.last_extent = ext
        out = vtkImageData.GetData(outInfo)
        out.Initialize()
        if any(ext[2 * a] > ext[2 * a + 1] for a in range(3)):  # an empty request
            return 1
        out.SetExtent(*ext)
        out.SetOrigin(*sdf["origin"])
        out.SetSpacing(*sdf["spacing"])
        piece = self._piece(sdf, ext)
        for name in ("sdf", "segment"):
            arr = numpy_to_vtk(np.ascontiguousarray(piece[name]).ravel(), deep=1)
            arr.SetName(name)
            out.GetPointData().AddArray(arr)
        out.GetPointData().SetActiveScalars("sdf")
        ghosts = info.Get(sddp.UPDATE_NUMBER_OF_GHOST_LEVELS()) or 0
        if ghosts > 0:
            self._mark_ghosts(out, ext, whole, ghosts)
        return 1

    @staticmethod
    def _mark_ghosts(out, ext, whole, ghosts):
        """The executive grew the piece by ``ghosts`` layers on every side inside the whole
        extent; the cells of those layers are marked DUPLICATECELL in ``vtkGhostType``."""
        import numpy as np
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonDataModel import vtkDataSetAttributes as attrs

        inside = []
        for a in range(3):
            lo = ext[2 * a] + (ghosts if ext[2 * a] > whole[2 * a] else 0)
            hi = ext[2 * a + 1] - (ghosts if ext[2 * a + 1] < whole[2 * a + 1] else 0)
            cells = np.arange(ext[2 * a], max(ext[2 * a + 1], ext[2 * a] + 1))
            inside.append((cells >= lo) & (cells < max(hi, lo + 1)))
        mask = inside[2][:, None, None] & inside[1][None, :, None] & inside[0][None, None, :]
        ghost = np.where(mask, 0, attrs.DUPLICATECELL).astype(np.uint8)
        arr = numpy_to_vtk(ghost.ravel(), deep=1)
        arr.SetName(attrs.GhostArrayName())
        out.GetCellData().AddArray(arr)


@smproxy.filter(name="VesselSurface", label="Vessel Surface")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=True)
class VesselSurface(_Algorithm):
    """The zero level set of the exact distance (SkeletonSDF.to_mesh): a closed triangle
    surface with point array ``segment``. Keep Thin Vessels draws the vessels thinner than a
    voxel one voxel thick (``min_radius="voxel"``) instead of losing them."""

    label = "Vessel Surface"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._resolution, self._spacing, self._device, self._keep = 128, 0.0, "", 0

    @smproperty.xml("""<IntVectorProperty name="KeepThinVessels" command="SetKeepThinVessels"
                        number_of_elements="1" default_values="0">
                        <BooleanDomain name="bool"/>
                        <Documentation>Draw the vessels thinner than a voxel one voxel
                        thick (else the exact level set, which loses them).</Documentation>
                        </IntVectorProperty>""")
    def SetKeepThinVessels(self, keep):
        self._set("_keep", int(keep))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        if not self._first_piece(outInfo):
            return 1
        kw = _grid_kwargs(self._resolution, self._spacing, -1.0, self._device)
        sdf = _vv().SkeletonSDF(_tree(self._input(inInfo)), **kw)
        return self._output(outInfo, sdf.to_mesh(min_radius="voxel" if self._keep else None))


@smproxy.filter(name="VesselConvolutionSurface", label="Vessel Convolution Surface")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=True)
class VesselConvolutionSurface(_Algorithm):
    """The convolution surface of the tree (Oeltze & Preim; vesselvtk.convolution_surface),
    point array ``segment``: the comparison reference of the seed paper's Fig. 7."""

    label = "Vessel Convolution Surface"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._resolution, self._spacing, self._iso, self._device = 128, 0.0, 0.5, ""

    @smproperty.doublevector(name="Iso", default_values=0.5)
    @smdomain.doublerange(min=0.01, max=0.99)
    def SetIso(self, v):
        self._set("_iso", float(v))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        if not self._first_piece(outInfo):
            return 1
        tree = _tree(self._input(inInfo))
        kw = {"resolution": self._resolution, "iso": self._iso, "device": self._device or None}
        if self._spacing > 0:
            kw["spacing"] = self._spacing
        return self._output(outInfo, _vv().convolution_surface(tree, **kw))


_WEIGHTS = ("reduced", "nodes", "distance")


@smproxy.filter(name="VesselLayout", label="Vessel Layout")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselLayout(_Algorithm):
    """The 2D graph of the tree's branching (Algorithm 1 of the seed paper): one line a tree
    edge, cell data ``segment`` and ``rgb`` (the HSV colours that link it to the 3D view)."""

    label = "Vessel Layout"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._radial, self._weights, self._point = 0, 0, (0.0, 0.0, 0.0)

    @smproperty.xml("""<IntVectorProperty name="Radial" command="SetRadial"
                        number_of_elements="1" default_values="0">
                        <BooleanDomain name="bool"/>
                        <Documentation>Radial layout (root at the centre) instead of
                        linear (root at the top).</Documentation></IntVectorProperty>""")
    def SetRadial(self, radial):
        self._set("_radial", int(radial))

    @smproperty.xml("""<IntVectorProperty name="Weights" command="SetWeights"
                        number_of_elements="1" default_values="0">
                        <EnumerationDomain name="enum">
                          <Entry value="0" text="reduced tree nodes"/>
                          <Entry value="1" text="tree nodes"/>
                          <Entry value="2" text="closeness to Reference Point"/>
                        </EnumerationDomain>
                        <Documentation>The subtree weight that shares out the range: node
                        counts of the reduced tree (the paper), of the full tree, or the
                        closeness to a point (Fig. 12).</Documentation></IntVectorProperty>""")
    def SetWeights(self, w):
        w = int(w)
        if not 0 <= w < len(_WEIGHTS):
            raise ValueError(f"Vessel Layout: Weights must be 0, 1 or 2, got {w}")
        self._set("_weights", w)

    @smproperty.doublevector(name="ReferencePoint", default_values=[0.0, 0.0, 0.0])
    def SetReferencePoint(self, x, y, z):
        self._set("_point", (float(x), float(y), float(z)))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        if not self._first_piece(outInfo):
            return 1
        tree = _tree(self._input(inInfo))
        weights = _WEIGHTS[self._weights]
        kw = {"reference_point": self._point} if weights == "distance" else {}
        layout = _vv().layout_tree(tree, weights=weights, **kw)
        return self._output(outInfo, layout.to_polydata("radial" if self._radial else "linear"))


@smproxy.filter(name="VesselRisk", label="Vessel Risk")
@smproperty.input(name="Surface", port_index=1)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselRisk(_Algorithm):
    """The tree with per-edge cell arrays ``surface`` (vessel wall to the surface of input 1,
    e.g. a tumour; negative inside it) and ``at_risk`` (closer than Margin)."""

    label = "Vessel Risk"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=2, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._margin = 15.0

    @smproperty.doublevector(name="Margin", default_values=15.0)
    @smdomain.doublerange(min=0.0, max=1000.0)
    def SetMargin(self, m):
        self._set("_margin", float(m))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        if not self._first_piece(outInfo):
            return 1
        from vesselvtk.analysis import risk_polydata

        tree = _tree(self._input(inInfo, 0))
        surface = self._input(inInfo, 1)
        if surface is None or surface.GetNumberOfPoints() == 0:
            raise ValueError("the surface (input 1) is empty")
        return self._output(outInfo, risk_polydata(tree, surfaces=[surface], margin=self._margin))


class _ImageFilter(_Algorithm):
    """A filter whose output is a whole ImageData computed from its inputs (cached until an
    input or a property changes): RequestInformation announces its extent, RequestData
    hands it out (on every rank the whole image; it is small beside the vessel SDF)."""

    def __init__(self, n_inputs):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=n_inputs, nOutputPorts=1,
                                        outputType="vtkImageData")
        self._resolution, self._spacing = 128, 0.0
        self._image, self._image_key = None, None

    def _grid_kw(self):
        return ({"spacing": self._spacing} if self._spacing > 0
                else {"resolution": self._resolution})

    def _make(self, inInfo):  # pragma: no cover - each subclass
        raise NotImplementedError

    def _cached(self, inInfo):
        key = (tuple(self._input(inInfo, k).GetMTime() if self._input(inInfo, k) else None
                     for k in range(self.GetNumberOfInputPorts())), self.GetMTime())
        if self._image is None or key != self._image_key:
            self._image = self._make(inInfo)
            self._image_key = key
        return self._image

    @_guarded
    def RequestInformation(self, request, inInfo, outInfo):
        from vtkmodules.vtkCommonDataModel import vtkDataObject

        for port in range(self.GetNumberOfInputPorts()):
            self.GetInputAlgorithm(port, 0).UpdatePiece(0, 1, 0)
        img = self._cached(inInfo)
        nx, ny, nz = img.GetDimensions()
        info = outInfo.GetInformationObject(0)
        info.Set(_sddp().WHOLE_EXTENT(), 0, nx - 1, 0, ny - 1, 0, nz - 1)
        info.Set(vtkDataObject.ORIGIN(), *img.GetOrigin())
        info.Set(vtkDataObject.SPACING(), *img.GetSpacing())
        return 1

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        return self._output(outInfo, self._cached(inInfo))


def _surface(poly, what):
    """A closed triangle surface from an input polydata (MeshError from vesselvtk if not)."""
    if poly is None or poly.GetNumberOfPoints() == 0:
        raise ValueError(f"the {what} input is empty")
    import pyvista as pv

    return pv.wrap(poly).triangulate()


@smproxy.filter(name="VesselMeshSDF", label="Vessel Mesh SDF")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=False)
class VesselMeshSDF(_ImageFilter):
    """The signed distance volume of a closed triangle surface (an organ, a tumour;
    vesselvtk.mesh_sdf, OpenCL): point array ``sdf``, negative inside. An open or
    inconsistently oriented surface is refused with the count of open edges."""

    label = "Vessel Mesh SDF"

    def __init__(self):
        _ImageFilter.__init__(self, 1)

    def _make(self, inInfo):
        return _vv().mesh_sdf(_surface(self._input(inInfo), "surface"), **self._grid_kw())


@smproxy.filter(name="VesselCarve", label="Vessel Carve")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=False)
class VesselCarve(_ImageFilter):
    """An organ surface carved by a ball (seed Fig. 11 right): the distance volume of the
    organ minus the ball (vesselvtk.sdf_difference of vesselvtk.mesh_sdf and
    vesselvtk.carve.sphere on the same grid), point array ``sdf``; its zero level set is the
    cut organ, always a closed surface."""

    label = "Vessel Carve"

    def __init__(self):
        _ImageFilter.__init__(self, 1)
        self._centre, self._radius = (0.0, 0.0, 0.0), 30.0

    @smproperty.doublevector(name="Centre", default_values=[0.0, 0.0, 0.0])
    def SetCentre(self, x, y, z):
        self._set("_centre", (float(x), float(y), float(z)))

    @smproperty.doublevector(name="Radius", default_values=30.0)
    @smdomain.doublerange(min=0.0, max=1000.0)
    def SetRadius(self, r):
        self._set("_radius", float(r))

    def _make(self, inInfo):
        vv = _vv()
        organ = vv.mesh_sdf(_surface(self._input(inInfo), "organ"), **self._grid_kw())
        return vv.sdf_difference(organ, vv.carve.sphere(self._centre, self._radius)
                                 .on_grid(organ))


@smproxy.filter(name="VesselBranchTable", label="Vessel Branch Table")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselBranchTable(_Algorithm):
    """One row a branch (VesselTree.branch_table): start and end node, edge count,
    length, chord, tortuosity, mean and minimum radius, Strahler order, parent branch."""

    label = "Vessel Branch Table"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkTable")

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        if not self._first_piece(outInfo):
            return 1
        import numpy as np
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonDataModel import vtkTable

        table = _tree(self._input(inInfo)).branch_table()
        out = vtkTable.GetData(outInfo)
        out.Initialize()
        for name, values in table.items():
            arr = numpy_to_vtk(np.ascontiguousarray(values), deep=1)
            arr.SetName(name)
            out.AddColumn(arr)
        return 1
