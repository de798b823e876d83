"""ParaView plugin for vesselvtk: read vessel trees, build their exact distance field and
surface, their 2D layout, and the wall distances to a tumour.

Load it in ParaView with Tools > Manage Plugins > Load New (this file), or in ``pvpython``
with ``LoadPlugin("plugins/vesselvtk_plugin.py", remote=False, ns=globals())``. ParaView's
Python must import ``vesselvtk`` and what it needs (pyvista, pyopencl with its PoCL):
put the virtual environment's ``site-packages`` on ``PYTHONPATH`` and let OpenCL find the
bundled PoCL (``OCL_ICD_VENDORS`` and ``LD_LIBRARY_PATH`` = ``site-packages/pyopencl/.libs``).
pyvista needs VTK >= 9.3.1, that is ParaView >= 5.12; Debian's ParaView 5.11 (VTK 9.2)
loads the plugin (after ``inspect.getargspec = inspect.getfullargspec``, which its
``paraview.detail.pythonalgorithm`` still imports) but cannot import pyvista.

Every class is a plain ``VTKPythonAlgorithmBase`` algorithm, so the same filters also run in
a VTK pipeline without ParaView (the ParaView decorators are then no-ops):

>>> import importlib.util
>>> spec = importlib.util.spec_from_file_location("vp", "plugins/vesselvtk_plugin.py")
>>> vp = importlib.util.module_from_spec(spec); spec.loader.exec_module(vp)  # doctest: +SKIP
>>> r = vp.VesselTreeReader(); r.SetFileName("sample_trees/liver_portal.swc")  # doctest: +SKIP
>>> r.Update(); r.GetOutputDataObject(0).GetNumberOfLines()                   # doctest: +SKIP
1000

Filters (the names ParaView shows): "Vessel Tree Reader" (.swc .tre .json; .vtp / .vtk
centerlines open with ParaView's own readers and go through the filters below, which
merge VMTK's overlapping centerlines), "Vessel SDF" (the signed distance volume: point
arrays ``sdf`` and ``segment``), "Vessel Surface" (its zero level set), "Vessel Layout"
(the 2D graph of Algorithm 1, linear or radial, with the HSV colours), "Vessel Risk" (input
0 the tree, input 1 a tumour surface: per-edge cell arrays ``surface`` (wall distance) and
``at_risk`` within a margin).
"""

import inspect

if not hasattr(inspect, "getargspec"):  # Debian's ParaView 5.11 on Python 3.11
    inspect.getargspec = inspect.getfullargspec

from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase  # noqa: E402

try:
    from paraview.util.vtkAlgorithm import smdomain, smhint, smproperty, smproxy  # noqa: E402
except ImportError:  # plain VTK: the decorators do nothing
    class _NoOp:
        def __getattr__(self, name):
            def factory(*args, **kwargs):
                return lambda f: f
            return factory

    smproxy = smproperty = smdomain = smhint = _NoOp()

paraview_plugin_name = "vesselvtk"
paraview_plugin_version = "0.1"


def _tree(poly):
    """A VesselTree from the input polydata (lines + a radius array)."""
    import vesselvtk as vv

    if poly is None or poly.GetNumberOfPoints() == 0:
        raise RuntimeError("vesselvtk: the input has no points")
    return vv.VesselTree.from_polydata(poly)


class _Algorithm(VTKPythonAlgorithmBase):
    """What every filter here shares: property setters and the data in and out."""

    def _set(self, name, value):
        if getattr(self, name, None) != value:
            setattr(self, name, value)
            self.Modified()

    @staticmethod
    def _input(inInfo, port=0):
        from vtkmodules.vtkCommonDataModel import vtkPolyData

        return vtkPolyData.GetData(inInfo[port], 0)

    def _output(self, outInfo, data):
        self.GetOutputData(outInfo, 0).ShallowCopy(data)
        return 1


@smproxy.reader(name="VesselTreeReader", label="Vessel Tree Reader",
                extensions="swc tre json", file_description="Vessel tree (vesselvtk)")
class VesselTreeReader(_Algorithm):
    """SWC, TubeTK .tre or vesselvtk JSON to polydata (one line a vessel edge, point data
    ``Radius``, cell data ``segment``), with vesselvtk's checks (a bad file raises a message
    naming its line)."""

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=0, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._filename = None

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions="swc tre json", file_description="Vessel tree")
    def SetFileName(self, name):
        self._set("_filename", name)

    def RequestData(self, request, inInfo, outInfo):
        import vesselvtk as vv

        if not self._filename:
            raise RuntimeError("Vessel Tree Reader: no file name")
        return self._output(outInfo, vv.read_tree(self._filename).to_polydata())


@smproxy.filter(name="VesselSDF", label="Vessel SDF")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselSDF(_Algorithm):
    """The exact signed distance volume of the tree (vesselvtk.SkeletonSDF, OpenCL): point
    arrays ``sdf`` (negative inside) and ``segment`` (nearest edge id)."""

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkImageData")
        self._resolution = 128
        self._volume = None

    @smproperty.intvector(name="Resolution", default_values=128)
    @smdomain.intrange(min=8, max=512)
    def SetResolution(self, n):
        self._set("_resolution", int(n))

    def _build(self, inInfo):
        import vesselvtk as vv

        tree = _tree(self._input(inInfo))
        self._volume = vv.SkeletonSDF(tree, resolution=self._resolution).volume

    def RequestInformation(self, request, inInfo, outInfo):
        # the grid follows the tree: bring the input up to date and build the volume here,
        # so that the output's extent, origin and spacing are known downstream
        from vtkmodules.vtkCommonDataModel import vtkDataObject
        from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

        self.GetInputAlgorithm(0, 0).Update()
        self._build(inInfo)
        v = self._volume
        info = outInfo.GetInformationObject(0)
        info.Set(sddp.WHOLE_EXTENT(), *v.GetExtent())
        info.Set(vtkDataObject.ORIGIN(), *v.GetOrigin())
        info.Set(vtkDataObject.SPACING(), *v.GetSpacing())
        return 1

    def RequestData(self, request, inInfo, outInfo):
        if self._volume is None:
            self._build(inInfo)
        return self._output(outInfo, self._volume)


@smproxy.filter(name="VesselSurface", label="Vessel Surface")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselSurface(_Algorithm):
    """The zero level set of the exact distance (SkeletonSDF.to_mesh): a closed triangle
    surface with point array ``segment``."""

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._resolution = 128

    @smproperty.intvector(name="Resolution", default_values=128)
    @smdomain.intrange(min=8, max=512)
    def SetResolution(self, n):
        self._set("_resolution", int(n))

    def RequestData(self, request, inInfo, outInfo):
        import vesselvtk as vv

        sdf = vv.SkeletonSDF(_tree(self._input(inInfo)), resolution=self._resolution)
        return self._output(outInfo, sdf.to_mesh())


@smproxy.filter(name="VesselLayout", label="Vessel Layout")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselLayout(_Algorithm):
    """The 2D graph of the tree's branching (Algorithm 1 of the seed paper): one line a tree
    edge, cell data ``segment`` and ``rgb`` (the HSV colours that link it to the 3D view)."""

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=1, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._radial = 0

    @smproperty.xml("""<IntVectorProperty name="Radial" command="SetRadial"
                        number_of_elements="1" default_values="0">
                        <BooleanDomain name="bool"/>
                        <Documentation>Radial layout (root at the centre) instead of
                        linear (root at the top).</Documentation></IntVectorProperty>""")
    def SetRadial(self, radial):
        self._set("_radial", int(radial))

    def RequestData(self, request, inInfo, outInfo):
        import vesselvtk as vv

        layout = vv.layout_tree(_tree(self._input(inInfo)))
        return self._output(outInfo, layout.to_polydata("radial" if self._radial else "linear"))


@smproxy.filter(name="VesselRisk", label="Vessel Risk")
@smproperty.input(name="Surface", port_index=1)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class VesselRisk(_Algorithm):
    """The tree with per-edge cell arrays ``surface`` (vessel wall to the surface of input 1,
    e.g. a tumour; negative inside it) and ``at_risk`` (closer than Margin)."""

    def __init__(self):
        VTKPythonAlgorithmBase.__init__(self, nInputPorts=2, nOutputPorts=1,
                                        outputType="vtkPolyData")
        self._margin = 15.0

    @smproperty.doublevector(name="Margin", default_values=15.0)
    @smdomain.doublerange(min=0.0, max=1000.0)
    def SetMargin(self, m):
        self._set("_margin", float(m))

    def RequestData(self, request, inInfo, outInfo):
        from vesselvtk.analysis import risk_polydata

        tree = _tree(self._input(inInfo, 0))
        surface = self._input(inInfo, 1)
        if surface is None or surface.GetNumberOfPoints() == 0:
            raise RuntimeError("Vessel Risk: the surface (input 1) is empty")
        return self._output(outInfo, risk_polydata(tree, surfaces=[surface], margin=self._margin))
