"""The ParaView picture of the gallery: the SDF contour of the 6000-edge liver sample at
512^3, built by the plugin's Vessel SDF in pvbatch and coloured by ``segment``
(``paraview_sdf_contour.png``). Needs ParaView (``apt-get install paraview
python3-paraview``); runs ``plugins/examples/sdf_mpi.py`` through ``vesselvtk paraview``,
on ``--ranks N`` MPI ranks when given.

    python docs/gallery/make_paraview_gallery.py [--ranks 2] [--resolution 512]
"""

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--ranks", type=int, default=1)
    p.add_argument("--resolution", type=int, default=512)
    args = p.parse_args()
    cmd = [sys.executable, "-m", "vesselvtk.cli.main", "paraview", "pvbatch",
           str(ROOT / "plugins" / "examples" / "sdf_mpi.py"), "--resolution",
           str(args.resolution), "--size", "1200", "900", "--no-write",
           "-o", str(HERE / "paraview_sdf_contour")]
    env = dict(os.environ)
    if args.ranks > 1:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd = [shutil.which("mpirun") or "mpirun", "--oversubscribe", "-np", str(args.ranks),
               *cmd]
    subprocess.run(cmd, check=True, env=env)


if __name__ == "__main__":
    main()
