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
  in ParaView's output window, naming the filter, and produces no output (0 points; the
  image filters find what they can in RequestInformation and then announce an empty
  extent); the library's warnings are warning lines there, naming properties, not keywords.

Every class is a plain ``VTKPythonAlgorithmBase`` algorithm, so the same filters also run in
a VTK pipeline without ParaView (the ParaView decorators are then no-ops):

>>> import importlib.util
>>> spec = importlib.util.spec_from_file_location("vp", "plugins/vesselvtk_plugin.py")
>>> vp = importlib.util.module_from_spec(spec); spec.loader.exec_module(vp)  # doctest: +SKIP
>>> r = vp.VesselTreeReader(); r.SetFileName("sample_trees/liver_portal.swc")  # doctest: +SKIP
>>> r.Update(); r.GetOutputDataObject(0).GetNumberOfLines()                   # doctest: +SKIP
1000

Filters (the names ParaView shows, under the "vesselvtk" category):

* "Vessel Tree Reader" (.swc .tre .json .vtp .vtk: VMTK centerlines are merged into one tree):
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

Under MPI the filters need their whole input: every rank asks its inputs for its own piece
(piece ``rank`` of ``ranks``, the request ParaView's views make, so a shared upstream keeps
one copy of its data for its other consumers) and the filter gathers the pieces into a copy
of its own (:meth:`_Algorithm._whole`). The tree filters produce their output on the first
piece only (empty elsewhere), so nothing is drawn or written twice; Vessel SDF gives every
rank its own extent, built for that extent only; Vessel Mesh SDF and Vessel Carve compute
the whole image on every rank and hand out the extent each rank asks for.
"""

import functools
import importlib.util
import inspect
import math
import os
import sys
import warnings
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


def _report_warning(text):
    """One warning line in ParaView's output window."""
    vtkOutputWindow.GetInstance().DisplayWarningText(text + "\n")


# the library's keyword names in its warnings, and the property the user sets instead
_USER_TERMS = (("min_radius='voxel'", "the Keep Thin Vessels checkbox"),
               ("a finer spacing", "a finer Spacing (or a higher Resolution)"))

_ERRORS = (ValueError, RuntimeError, OSError, MemoryError, KeyError, TypeError)


def _guarded(method):
    """A pipeline pass that reports a bad input as one line naming the filter (and keeps it
    in ``error_message``) instead of a traceback, and the library's warnings as warning lines
    in the output window (``warning_messages``, in the user's terms: property names, not
    keywords). A failed pass leaves its outputs empty. An error found by RequestInformation
    (before the extent is announced) announces an empty extent and is reported once: the
    RequestData of the same pass then only empties the output and fails."""
    info_pass = method.__name__ == "RequestInformation"

    @functools.wraps(method)
    def run(self, request, inInfo, outInfo):
        if info_pass:
            self._info_error = None
        elif self._info_error is not None:      # already reported by RequestInformation
            _empty_outputs(outInfo)
            return 0
        self.error_message = None
        if info_pass or not self._has_information:
            self.warning_messages = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = method(self, request, inInfo, outInfo)
            except _ERRORS as err:
                self.error_message = f"{self.label}: {err}"
                # under MPI every rank finds the same in RequestInformation (the same whole
                # input and properties): the first one says it
                if not info_pass or _rank_and_size()[0] == 0:
                    _report(self.error_message)
                _empty_outputs(outInfo)
                if info_pass:   # an empty extent: nothing downstream to build or draw
                    self._info_error = self.error_message
                    _announce_empty(outInfo)
                    result = 1
                else:
                    result = 0
        for w in caught:
            if issubclass(w.category, UserWarning):
                text = str(w.message)
                for keyword, term in _USER_TERMS:
                    text = text.replace(keyword, term)
                self.warning_messages.append(f"{self.label}: {text}")
                _report_warning(self.warning_messages[-1])
            else:
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        return result
    return run


def _empty_outputs(outInfo):
    from vtkmodules.vtkCommonDataModel import vtkDataObject

    for k in range(outInfo.GetNumberOfInformationObjects()):
        data = outInfo.GetInformationObject(k).Get(vtkDataObject.DATA_OBJECT())
        if data is not None:
            data.Initialize()


def _announce_empty(outInfo):
    """An empty whole extent on the image outputs (0 points downstream)."""
    sddp = _sddp()
    for k in range(outInfo.GetNumberOfInformationObjects()):
        info = outInfo.GetInformationObject(k)
        info.Set(sddp.WHOLE_EXTENT(), 0, -1, 0, -1, 0, -1)


def _sddp():
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline

    return vtkStreamingDemandDrivenPipeline


def _tree(poly):
    """A VesselTree from the input polydata (lines + a radius array)."""
    vv = _vv()
    if poly is None or poly.GetNumberOfPoints() == 0:
        raise ValueError("the input tree has no points")
    return vv.VesselTree.from_polydata(poly)


# -- MPI: every rank reads its own piece of an input; the filters gather the whole ---------
_GATHER_TAG = 48611


def _controller():
    """The MPI controller when there are several processes, else None."""
    try:
        from vtkmodules.vtkParallelCore import vtkMultiProcessController
    except ImportError:  # pragma: no cover - VTK without the parallel kit
        return None
    c = vtkMultiProcessController.GetGlobalController()
    return c if c is not None and c.GetNumberOfProcesses() > 1 else None


def _rank_and_size():
    c = _controller()
    return (c.GetLocalProcessId(), c.GetNumberOfProcesses()) if c is not None else (0, 1)


def _any_rank(c, flag):
    """Whether ``flag`` holds on some rank (a collective call: every rank makes it)."""
    from vtkmodules.vtkCommonCore import vtkIntArray
    from vtkmodules.vtkParallelCore import vtkCommunicator

    send, recv = vtkIntArray(), vtkIntArray()
    send.InsertNextValue(int(bool(flag)))
    c.AllReduce(send, recv, vtkCommunicator.MAX_OP)
    return recv.GetValue(0) > 0


def _gather(c, local):
    """The pieces of all ranks as one new polydata on every rank (collective). The ranks'
    own pieces are read, never changed; ghost cells are dropped, and the points shared by
    two pieces merged (exactly coincident ones only), so that a tree or a closed surface cut
    into pieces is whole again. With one non-empty piece that piece is passed on as is."""
    from vtkmodules.vtkCommonDataModel import vtkPolyData

    mine = vtkPolyData()
    if local is not None:
        mine.ShallowCopy(local)
        if mine.GetCellData().GetArray("vtkGhostType") is not None and \
                hasattr(mine, "RemoveGhostCells"):
            mine.RemoveGhostCells()
    rank, size = c.GetLocalProcessId(), c.GetNumberOfProcesses()
    if rank == 0:
        pieces = [mine]
        for r in range(1, size):
            piece = vtkPolyData()
            c.Receive(piece, r, _GATHER_TAG)
            pieces.append(piece)
        pieces = [p for p in pieces if p.GetNumberOfPoints() > 0]
        if len(pieces) <= 1:
            whole = pieces[0] if pieces else vtkPolyData()
        else:
            from vtkmodules.vtkFiltersCore import vtkAppendPolyData, vtkCleanPolyData

            append = vtkAppendPolyData()
            for p in pieces:
                append.AddInputData(p)
            clean = vtkCleanPolyData()
            clean.SetInputConnection(append.GetOutputPort())
            clean.SetTolerance(0.0)
            clean.ConvertLinesToPointsOff()
            clean.ConvertPolysToLinesOff()
            clean.ConvertStripsToPolysOff()
            clean.Update()
            whole = clean.GetOutput()
    else:
        c.Send(mine, 0, _GATHER_TAG)
        whole = vtkPolyData()
    c.Broadcast(whole, 0)
    return whole


def _identity(data):
    """The data object and its modification time (the VTK object's address: Python wrappers
    come and go), None for no data."""
    if data is None:
        return None
    return (getattr(data, "__this__", id(data)), data.GetMTime())


def _requested_extent(info, whole):
    """The UPDATE_EXTENT asked of an image output, clipped to ``whole`` (may be empty)."""
    sddp = _sddp()
    ext = tuple(info.Get(sddp.UPDATE_EXTENT())) if info.Has(sddp.UPDATE_EXTENT()) else whole
    return tuple(max(ext[2 * a], whole[2 * a]) if b == 0 else min(ext[2 * a + 1], whole[2 * a + 1])
                 for a in range(3) for b in range(2))


def _is_empty(ext):
    return any(ext[2 * a] > ext[2 * a + 1] for a in range(3))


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


class _Algorithm(VTKPythonAlgorithmBase):
    """What every filter here shares: property setters, whole inputs, the data out."""

    label = "vesselvtk"
    error_message = None
    warning_messages = ()
    _info_error = None
    _has_information = False   # a guarded RequestInformation runs before RequestData

    def _set(self, name, value):
        if getattr(self, name, None) != value:
            setattr(self, name, value)
            self.Modified()

    @staticmethod
    def _input(inInfo, port=0):
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        if inInfo[port].GetNumberOfInformationObjects() == 0:
            return None
        return vtkPolyData.GetData(inInfo[port], 0)

    def _whole(self, inInfo, port=0):
        """The whole input of ``port`` on this rank: the input itself in one process; under
        MPI the pieces of all ranks gathered (each rank asks its inputs for its own piece,
        the request every other consumer makes, so a shared upstream is neither re-executed
        nor left holding the whole data on every rank). Every rank calls this in the same
        passes (a collective call); the gathered input is kept while no rank's piece
        changed."""
        local = self._input(inInfo, port)
        c = _controller()
        if c is None:
            return local
        key = _identity(local)
        cache = self.__dict__.setdefault("_gathered", {})
        stale = port not in cache or cache[port][0] != key
        if _any_rank(c, stale):
            cache[port] = (key, _gather(c, local))
        return cache[port][1]

    def RequestUpdateExtent(self, request, inInfo, outInfo):
        # each rank asks every input for its own piece (piece `rank` of `ranks`, what
        # ParaView asks of a source for its views), without ghost cells; _whole gathers them
        sddp = _sddp()
        rank, size = _rank_and_size()
        for port in range(self.GetNumberOfInputPorts()):
            for k in range(inInfo[port].GetNumberOfInformationObjects()):
                info = inInfo[port].GetInformationObject(k)
                info.Set(sddp.UPDATE_PIECE_NUMBER(), rank)
                info.Set(sddp.UPDATE_NUMBER_OF_PIECES(), size)
                info.Set(sddp.UPDATE_NUMBER_OF_GHOST_LEVELS(), 0)
        return 1

    def _update_inputs(self):
        """Bring the inputs up to date (RequestInformation: the grid follows them), each
        rank its own piece, as RequestUpdateExtent asks."""
        rank, size = _rank_and_size()
        for port in range(self.GetNumberOfInputPorts()):
            if self.GetNumberOfInputConnections(port):
                self.GetInputAlgorithm(port, 0).UpdatePiece(rank, size, 0)

    @staticmethod
    def _first_piece(outInfo):
        info = outInfo.GetInformationObject(0)
        sddp = _sddp()
        return (not info.Has(sddp.UPDATE_PIECE_NUMBER())
                or info.Get(sddp.UPDATE_PIECE_NUMBER()) <= 0)

    def _output(self, outInfo, data):
        self.GetOutputData(outInfo, 0).ShallowCopy(data)
        return 1

    # -- the properties every volume-building filter shares (checked when it runs) -----
    min_resolution = 7

    def _check_grid(self):
        """Spacing > 0, or 0 for Resolution (at least the library's minimum)."""
        h = self._spacing
        if not (h >= 0 and math.isfinite(h)):
            raise ValueError(f"Spacing must be positive (or 0: use Resolution), got {h:g}")
        if h == 0 and self._resolution < self.min_resolution:
            raise ValueError(f"Resolution must be at least {self.min_resolution} "
                             f"(or set Spacing), got {self._resolution}")


def _grid_properties(device=True, min_resolution=7):
    """Class decorator (put it below the ParaView decorators, so it runs first): the
    Resolution and Spacing (and Device) properties every volume-building filter has, with
    the library's smallest Resolution as the property's minimum (``min_resolution``: 7 for
    the distance volumes, whose default grid has two voxels a side around the bounds, 8 for
    the convolution surface). ParaView reads the properties of the decorated class itself,
    not of its bases."""

    @smproperty.intvector(name="Resolution", default_values=128)
    @smdomain.intrange(min=min_resolution, max=1024)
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
        cls.min_resolution = min_resolution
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


_TREE_SUFFIXES = "swc tre json vtp vtk"


@smproxy.reader(name="VesselTreeReader", label="Vessel Tree Reader",
                extensions=_TREE_SUFFIXES, file_description="Vessel tree (vesselvtk)")
class VesselTreeReader(_Algorithm):
    """SWC, TubeTK .tre, vesselvtk JSON, or VTP / legacy VTK centerlines (VMTK's overlapping
    centerlines are merged) to polydata: one line a vessel edge, point data ``Radius``, cell
    data ``segment``; a bad file gives a message naming its line."""

    label = "Vessel Tree Reader"
    suffixes = tuple("." + s for s in _TREE_SUFFIXES.split())

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=0, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._filename = None

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions=_TREE_SUFFIXES, file_description="Vessel tree")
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
    built by ``SkeletonSDF(extent=...)``: each MPI rank computes just its piece.
    RequestInformation checks what it can before it announces the extent (the properties,
    the tree, the Device, a grid beyond 2^31 voxels or the memory a rank's share needs):
    then it announces an empty extent instead."""

    label = "Vessel SDF"
    _has_information = True

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkImageData")
        self._resolution, self._spacing, self._padding, self._device = 128, 0.0, -1.0, ""
        self._key = None
        self._sdf = None
        self._failed = None
        self.last_extent = None

    @smproperty.doublevector(name="Padding", default_values=-1.0)
    @smdomain.doublerange(min=-1.0, max=100.0)
    def SetPadding(self, p):
        """Margin around the tree; -1 is the default (twice the largest radius)."""
        self._set("_padding", float(p))

    def _grid(self, inInfo):
        """The grid for the current input and properties (cached, nothing built): a dict
        with the tree, ``dims``, ``origin``, ``spacing`` and the SkeletonSDF keywords."""
        poly = self._whole(inInfo)
        key = (_identity(poly), self._resolution, self._spacing, self._padding, self._device)
        if self._sdf is None or key != self._key:
            self._sdf = self._key = None
            self._check_grid()
            p = self._padding
            if not (p >= 0 or p == -1):
                raise ValueError(f"Padding must be at least 0 (or -1: twice the largest "
                                 f"radius), got {p:g}")
            tree = _tree(poly)
            kw = _grid_kwargs(self._resolution, self._spacing, self._padding, self._device)
            grid_kw = {k: v for k, v in kw.items() if k != "device"}
            origin, spacing, dims = _vv().SkeletonSDF.grid_of(tree, **grid_kw)
            self._sdf = {"tree": tree, "kw": kw, "dims": dims, "origin": tuple(origin),
                         "spacing": tuple(spacing)}
            self._key = key
        return self._sdf

    def _preflight(self, grid):
        """What fails whatever the extent asked: the Device, and a grid whose share of one
        rank (its voxels over the ranks, a lower bound of the largest piece) is more than
        SkeletonSDF builds (2^31 voxels) or than the memory holds (16 bytes a voxel: the
        build's 8 and the output's copy of them)."""
        from vesselvtk.cl import get_runtime

        runtime = get_runtime(self._device or None)
        nx, ny, nz = grid["dims"]
        n = nx * ny * nz
        ranks = _rank_and_size()[1]
        share = -(-n // ranks)
        per_rank = f", {share:,} a rank" if ranks > 1 else ""
        what = f"the grid of {nx} x {ny} x {nz} voxels ({n:,}{per_rank})"
        hint = "raise Spacing or lower Resolution" + (" (or use more ranks)" if ranks > 1 else "")
        _vv()
        from vesselvtk.sdf import check_volume

        check_volume(share, what=what, copies=2, runtime=runtime, hint=hint)

    def _piece(self, grid, ext):
        """The (nz, ny, nx) arrays ``sdf`` and ``segment`` of the voxels of ``ext`` only
        (``SkeletonSDF(extent=...)``: the same voxels as the whole build, bit for bit)."""
        import numpy as np

        sdf = _vv().SkeletonSDF(grid["tree"], extent=ext, **grid["kw"])
        nx, ny, nz = sdf.out_dims
        vol = sdf.volume   # a copy (8 bytes a voxel, beside the build's 8 until it goes)
        del sdf
        return {name: np.asarray(vol.point_data[name]).reshape(nz, ny, nx)
                for name in ("sdf", "segment")}

    @_guarded
    def RequestInformation(self, request, inInfo, outInfo):
        # the grid follows the tree: bring the input up to date first
        from vtkmodules.vtkCommonDataModel import vtkDataObject
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        sddp = _sddp()
        self._update_inputs()
        sdf = self._grid(inInfo)
        self._preflight(sdf)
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
        ext = _requested_extent(info, whole)
        self.last_extent = ext
        out = vtkImageData.GetData(outInfo)
        out.Initialize()
        if _is_empty(ext):  # an empty request
            return 1
        if self._failed is not None and self._failed[0] == (self._key, ext):
            self.error_message = self._failed[1]    # reported when it failed
            return 0
        try:
            piece = self._piece(sdf, ext)           # before the output gets an extent
        except _ERRORS as err:
            self._failed = ((self._key, ext), f"{self.label}: {err}")
            raise
        out.SetExtent(*ext)
        out.SetOrigin(*sdf["origin"])
        out.SetSpacing(*sdf["spacing"])
        for name in ("sdf", "segment"):
            # no copy: the VTK array keeps the numpy array (the piece's own copy) alive
            arr = numpy_to_vtk(np.ascontiguousarray(piece[name]).ravel(), deep=0)
            arr.SetName(name)
            out.GetPointData().AddArray(arr)
        out.GetPointData().SetActiveScalars("sdf")
        ghosts = info.Get(sddp.UPDATE_NUMBER_OF_GHOST_LEVELS()) or 0
        if ghosts > 0:
            _mark_ghosts(out, ext, whole, ghosts)
        return 1


@smproxy.filter(name="VesselSurface", label="Vessel Surface")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=True)
class VesselSurface(_Algorithm):
    """The zero level set of the exact distance (SkeletonSDF.to_mesh): a closed triangle
    surface with point array ``segment``. Keep Thin Vessels draws the vessels thinner than a
    voxel one voxel thick (``min_radius="voxel"``) instead of losing them; without it the
    count of the lost edges is a warning in the output window."""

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
        poly = self._whole(inInfo)
        if not self._first_piece(outInfo):
            return 1
        self._check_grid()
        kw = _grid_kwargs(self._resolution, self._spacing, -1.0, self._device)
        sdf = _vv().SkeletonSDF(_tree(poly), **kw)
        return self._output(outInfo, sdf.to_mesh(min_radius="voxel" if self._keep else None))


def _convolution_cutoff():
    """The library's default cutoff of the kernels (Iso * cutoff must lie in (0, 1))."""
    import inspect as _inspect

    return _inspect.signature(_vv().convolution_surface).parameters["cutoff"].default


@smproxy.filter(name="VesselConvolutionSurface", label="Vessel Convolution Surface")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@_grid_properties(device=True, min_resolution=8)
class VesselConvolutionSurface(_Algorithm):
    """The convolution surface of the tree (Oeltze & Preim; vesselvtk.convolution_surface),
    point array ``segment``: the comparison reference of the seed paper's Fig. 7. The field
    is 1 on a lone vessel's axis and 0.5 on its wall (Iso 0.5); an Iso the field reaches
    nowhere gives an empty output and a warning saying so."""

    label = "Vessel Convolution Surface"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._resolution, self._spacing, self._iso, self._device = 128, 0.0, 0.5, ""

    @smproperty.doublevector(name="Iso", default_values=0.5)
    @smdomain.doublerange(min=0.01, max=0.99)
    def SetIso(self, v):
        """The level of the field (1 on a vessel's axis, 0.5 on its wall)."""
        self._set("_iso", float(v))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        poly = self._whole(inInfo)
        if not self._first_piece(outInfo):
            return 1
        self._check_grid()
        iso, top = self._iso, 1.0 / _convolution_cutoff()
        if not 0.0 < iso < top:
            raise ValueError(f"Iso must lie in (0, {top:g}) (0.5: the vessel wall), got {iso:g}")
        tree = _tree(poly)
        kw = {"resolution": self._resolution, "iso": iso, "device": self._device or None}
        if self._spacing > 0:
            kw["spacing"] = self._spacing
        surface = _vv().convolution_surface(tree, **kw)
        if surface.GetNumberOfPoints() == 0:
            warnings.warn(f"no surface: the field reaches Iso {iso:g} nowhere (it is 1 on a "
                          f"lone vessel's axis, a little more where branches blend, and 0.5 on "
                          f"the vessel wall); lower Iso")
        return self._output(outInfo, surface)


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
        # checked when the filter runs, like every property here
        self._set("_weights", w)

    @smproperty.doublevector(name="ReferencePoint", default_values=[0.0, 0.0, 0.0])
    def SetReferencePoint(self, x, y, z):
        self._set("_point", (float(x), float(y), float(z)))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        poly = self._whole(inInfo)
        if not self._first_piece(outInfo):
            return 1
        w = self._weights
        if w not in range(len(_WEIGHTS)):
            raise ValueError(f"Weights must be 0 (reduced tree nodes), 1 (tree nodes) or 2 "
                             f"(closeness to Reference Point), got {w}")
        tree = _tree(poly)
        weights = _WEIGHTS[int(w)]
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
    e.g. a tumour; negative inside it) and ``at_risk`` (closer than Margin). Input 1 is
    optional for the pipeline, so that a missing Surface is one message of the filter's."""

    label = "Vessel Risk"

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=2, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._margin = 15.0

    def FillInputPortInformation(self, port, info):
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        VTKPythonAlgorithmBase.FillInputPortInformation(self, port, info)
        if port == 1:
            info.Set(vtkAlgorithm.INPUT_IS_OPTIONAL(), 1)
        return 1

    @smproperty.doublevector(name="Margin", default_values=15.0)
    @smdomain.doublerange(min=0.0, max=1000.0)
    def SetMargin(self, m):
        self._set("_margin", float(m))

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        connected = inInfo[1].GetNumberOfInformationObjects() > 0
        poly = self._whole(inInfo, 0)
        surface = self._whole(inInfo, 1) if connected else None
        if not self._first_piece(outInfo):
            return 1
        from vesselvtk.analysis import risk_polydata

        if not connected:
            raise ValueError("no Surface is connected (input 1: the tumour or organ "
                             "surface the distances are measured to)")
        tree = _tree(poly)
        if surface is None or surface.GetNumberOfPoints() == 0:
            raise ValueError("the surface (input 1) is empty")
        out = risk_polydata(tree, surfaces=[surface], margin=self._margin)
        out.GetCellData().RemoveArray("path")     # no access path here: +inf everywhere
        return self._output(outInfo, out)


class _ImageFilter(_Algorithm):
    """A filter whose output is an ImageData computed whole from its inputs (cached until an
    input or a property changes): RequestInformation computes it and announces its whole
    extent (an empty one if it failed), RequestData hands out the extent asked for (under
    MPI each rank its piece, with the ghost layers asked for, so that a contour is not drawn
    once a rank; every rank computes the whole image, which is small beside the vessel
    SDF)."""

    _has_information = True

    def __init__(self, n_inputs):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=n_inputs, nOutputPorts=1,
                                        outputType="vtkImageData")
        self._resolution, self._spacing = 128, 0.0
        self._image, self._image_key = None, None
        self.last_extent = None

    def _grid_kw(self):
        return ({"spacing": self._spacing} if self._spacing > 0
                else {"resolution": self._resolution})

    def _make(self, inputs):  # pragma: no cover - each subclass
        raise NotImplementedError

    def _cached(self, inInfo):
        inputs = [self._whole(inInfo, k) for k in range(self.GetNumberOfInputPorts())]
        key = (tuple(_identity(p) for p in inputs), self.GetMTime())
        if self._image is None or key != self._image_key:
            self._image = self._image_key = None
            self._check_grid()
            self._image = self._make(inputs)
            self._image_key = key
        return self._image

    @_guarded
    def RequestInformation(self, request, inInfo, outInfo):
        from vtkmodules.vtkCommonDataModel import vtkDataObject
        from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm

        self._update_inputs()
        img = self._cached(inInfo)
        info = outInfo.GetInformationObject(0)
        info.Set(_sddp().WHOLE_EXTENT(), *img.GetExtent())
        info.Set(vtkDataObject.ORIGIN(), *img.GetOrigin())
        info.Set(vtkDataObject.SPACING(), *img.GetSpacing())
        info.Set(vtkAlgorithm.CAN_PRODUCE_SUB_EXTENT(), 1)
        return 1

    @_guarded
    def RequestData(self, request, inInfo, outInfo):
        from vtkmodules.vtkCommonDataModel import vtkImageData

        img = self._cached(inInfo)
        info = outInfo.GetInformationObject(0)
        whole = tuple(img.GetExtent())
        ext = _requested_extent(info, whole)
        self.last_extent = ext
        out = vtkImageData.GetData(outInfo)
        out.Initialize()
        if _is_empty(ext):
            return 1
        if ext == whole:
            out.ShallowCopy(img)
        else:   # the voxels of ext, extent and arrays kept (VTK's own sub-volume filter)
            from vtkmodules.vtkImagingCore import vtkExtractVOI

            voi = vtkExtractVOI()
            voi.SetInputData(img)
            voi.SetVOI(*ext)
            voi.Update()
            out.ShallowCopy(voi.GetOutput())
        ghosts = info.Get(_sddp().UPDATE_NUMBER_OF_GHOST_LEVELS()) or 0
        if ghosts > 0 and ext != whole:
            _mark_ghosts(out, ext, whole, ghosts)
        return 1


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

    def _make(self, inputs):
        return _vv().mesh_sdf(_surface(inputs[0], "surface"), **self._grid_kw())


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

    def _make(self, inputs):
        vv = _vv()
        organ = vv.mesh_sdf(_surface(inputs[0], "organ"), **self._grid_kw())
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
        poly = self._whole(inInfo)
        if not self._first_piece(outInfo):
            return 1
        import numpy as np
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonDataModel import vtkTable

        table = _tree(poly).branch_table()
        out = vtkTable.GetData(outInfo)
        out.Initialize()
        for name, values in table.items():
            arr = numpy_to_vtk(np.ascontiguousarray(values), deep=1)
            arr.SetName(name)
            out.AddColumn(arr)
        return 1
