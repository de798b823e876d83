"""pvbatch example: the SDF of a vessel tree built on N ranks, contoured, rendered to a PNG
coloured by ``segment`` and written as a partitioned image (.pvti, one piece a rank).

Run it through ``vesselvtk paraview`` (which loads the plugin), serial or on N ranks::

    vesselvtk paraview pvbatch plugins/examples/sdf_mpi.py
    mpirun -np 2 vesselvtk paraview pvbatch plugins/examples/sdf_mpi.py -o out/sdf_mpi

Options (after the script): ``--tree FILE`` (default the 6000-edge sample
``sample_trees/liver_portal_6k.swc``), ``--resolution N`` (512), ``-o PREFIX``
(``sdf_mpi``: writes PREFIX.png and PREFIX.pvti with its folder of pieces), ``--size W H``
(1200 900), ``--no-write`` (skip the .pvti). It prints the time of the SDF build (all ranks,
until every piece is done), of the contour and of the render.
"""

import argparse
import os
import sys
import time
from pathlib import Path

from paraview import servermanager as sm
from paraview.simple import (ColorBy, Contour, GetActiveViewOrCreate, GetColorTransferFunction,
                             Render, ResetCamera, SaveData, SaveScreenshot, Show,
                             VesselSDF, VesselTreeReader)

ROOT = Path(__file__).resolve().parents[2]
p = argparse.ArgumentParser(prog="sdf_mpi.py")
p.add_argument("--tree", default=str(ROOT / "sample_trees" / "liver_portal_6k.swc"))
p.add_argument("--resolution", type=int, default=512)
p.add_argument("-o", "--output", default="sdf_mpi")
p.add_argument("--size", type=int, nargs=2, default=(1200, 900))
p.add_argument("--no-write", action="store_true")
args = p.parse_args(sys.argv[1:])
Path(args.output).parent.mkdir(parents=True, exist_ok=True)

ranks = sm.vtkProcessModule.GetProcessModule().GetNumberOfLocalPartitions()
tree = VesselTreeReader(FileName=args.tree)
tree.UpdatePipeline()
t0 = time.perf_counter()
sdf = VesselSDF(Input=tree, Resolution=args.resolution)
sdf.UpdatePipeline()          # every rank builds its piece (the script itself runs on rank 0)
t1 = time.perf_counter()
contour = Contour(Input=sdf, ContourBy=["POINTS", "sdf"], Isosurfaces=[0.0],
                  ComputeScalars=False)
contour.UpdatePipeline()
t2 = time.perf_counter()

view = GetActiveViewOrCreate("RenderView")
view.ViewSize = list(args.size)
view.OrientationAxesVisibility = 0
view.Background = [1.0, 1.0, 1.0]
if hasattr(view, "UseColorPaletteForBackground"):
    view.UseColorPaletteForBackground = 0
display = Show(contour, view)
ColorBy(display, ("POINTS", "segment"))
lut = GetColorTransferFunction("segment")
if not lut.ApplyPreset("Turbo", True):
    lut.ApplyPreset("Jet", True)
display.SetScalarBarVisibility(view, False)
view.CameraPosition = [0.0, -1.0, 0.35]
view.CameraFocalPoint = [0.0, 0.0, 0.0]
view.CameraViewUp = [0.0, 0.0, 1.0]
ResetCamera(view)
view.GetActiveCamera().Dolly(1.5)
Render(view)
SaveScreenshot(args.output + ".png", view, ImageResolution=list(args.size))
t3 = time.perf_counter()
if not args.no_write:
    SaveData(args.output + ".pvti", proxy=sdf)
t4 = time.perf_counter()
info = sdf.GetDataInformation()
print(f"ranks {ranks}  resolution {args.resolution}  points {info.GetNumberOfPoints():,}  "
      f"sdf {t1 - t0:.2f} s  contour {t2 - t1:.2f} s  render {t3 - t2:.2f} s  "
      f"write {t4 - t3:.2f} s", flush=True)
print(f"wrote {os.path.abspath(args.output)}.png" + ("" if args.no_write else
      f" and {os.path.abspath(args.output)}.pvti"), flush=True)
