"""``vesselvtk paraview``: start ParaView (pvpython, pvbatch or the GUI) with the vesselvtk
plugin loaded and vesselvtk importable from ParaView's own Python.

ParaView ships its own Python, VTK and (on Debian) numpy; the virtual environment's
compiled packages must not be mixed into it. On first use for a given ParaView, this
command asks ParaView's Python what it has and installs what it lacks into the user's cache
(``$VESSELVTK_CACHE``, else ``$XDG_CACHE_HOME/vesselvtk``, else ``~/.cache/vesselvtk``),
folder ``paraview-<VTK version>-py<X.Y>/site``, with ``pip install --target --no-deps``:

* pyvista: the venv's version where ParaView's VTK is >= 9.3.1, else pyvista
  :data:`PYVISTA_FOR_VTK92` (0.48.4, the last release that supports VTK 9.2, which is what
  Debian 12's ParaView 5.11 has), with its pure-Python dependencies;
* pyopencl (the venv's version; its wheel uses no numpy C API, so it runs with ParaView's
  numpy) and pocl-binary-distribution (the CPU OpenCL device);
* a link to the vesselvtk package itself, and a ``sitecustomize.py`` that restores
  ``inspect.getargspec`` (Python 3.11 removed it; ParaView 5.11's Python-plugin loader
  still imports it before it reads any plugin).

numpy, scipy and matplotlib come from ParaView's Python (Debian: python3-numpy,
python3-scipy, python3-matplotlib). The program then starts with ``PYTHONPATH`` on that
folder and ``PV_PLUGIN_PATH`` on a folder holding the plugin, so the plugin's proxies are in
``paraview.simple`` from the start; the plugin itself sets up the OpenCL ICD. Without a
display (``DISPLAY`` unset) and with ``xvfb-run`` on PATH, the program runs under
``xvfb-run -a`` (Debian's ParaView renders through X). ``mpirun -np N vesselvtk paraview
pvbatch SCRIPT`` starts one pvbatch per rank (each exec'd in place of this process).

Examples
--------
.. code-block:: console

   $ vesselvtk paraview pvpython                      # an interactive pvpython
   $ vesselvtk paraview pvbatch plugins/examples/sdf_mpi.py --resolution 256
   $ mpirun -np 2 vesselvtk paraview pvbatch plugins/examples/sdf_mpi.py
   $ vesselvtk paraview paraview                      # the GUI, filters under "vesselvtk"
   $ vesselvtk paraview --env                         # the variables, to start it yourself
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from .common import UsageError

__all__ = ["PROGRAMS", "PYVISTA_FOR_VTK92", "cache_root", "find_program", "probe", "prepare",
           "requirements", "launch_environment", "cmd_paraview", "add_paraview_command"]

PROGRAMS = ("pvpython", "pvbatch", "paraview")
PYVISTA_FOR_VTK92 = "0.48.4"
# pure-Python dependencies of pyvista and pyopencl (installed only where ParaView lacks them)
_PYVISTA_DEPS = ("scooby", "pooch", "packaging", "requests", "urllib3", "idna",
                 "charset_normalizer", "certifi", "platformdirs", "typing_extensions")
_PYOPENCL_DEPS = ("pytools", "platformdirs", "typing_extensions", "siphash24")
# import name -> distribution name where they differ
_DIST = {"charset_normalizer": "charset-normalizer", "typing_extensions": "typing_extensions",
         "pocl_binary_distribution": "pocl-binary-distribution"}
_STAMP = 2  # bump when the layout of the prepared folder changes

_PROBE = r"""
import importlib.util, json, sys
out = {"python": "%d.%d" % sys.version_info[:2], "executable": sys.executable}
try:
    import vtkmodules
    out["vtk"] = vtkmodules.__version__
except ImportError:
    out["vtk"] = None
mods = {}
for name in NAMES:
    try:
        mods[name] = importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        mods[name] = False
out["modules"] = mods
try:
    import numpy
    out["numpy"] = numpy.__version__
except ImportError:
    out["numpy"] = None
with open(OUT, "w") as f:
    json.dump(out, f)
"""


def cache_root() -> Path:
    """The user's cache folder of vesselvtk: ``$VESSELVTK_CACHE``, else
    ``$XDG_CACHE_HOME/vesselvtk``, else ``~/.cache/vesselvtk``.

    Examples
    --------
    >>> from vesselvtk.cli.paraview import cache_root
    >>> cache_root().name in ("vesselvtk",) or "VESSELVTK_CACHE" in __import__("os").environ
    True
    """
    env = os.environ.get("VESSELVTK_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "vesselvtk"


def find_program(program: str = "pvpython", paraview_dir: str | None = None) -> Path:
    """The ParaView executable ``program`` (pvpython, pvbatch or paraview): in
    ``paraview_dir`` (or its ``bin/``) when given, else on PATH.

    Raises
    ------
    UsageError
        When it is not there (the message names where it looked and how to install it).

    Examples
    --------
    >>> from vesselvtk.cli.paraview import find_program
    >>> find_program("pvpython")                       # doctest: +SKIP
    PosixPath('/usr/bin/pvpython')
    """
    if program not in PROGRAMS:
        raise UsageError(f"unknown ParaView program {program!r}; one of {', '.join(PROGRAMS)}")
    if paraview_dir:
        base = Path(paraview_dir).expanduser()
        for cand in (base / program, base / "bin" / program):
            if cand.is_file() and os.access(cand, os.X_OK):
                return cand
        raise UsageError(f"no {program} in {base} or {base / 'bin'}")
    found = shutil.which(program)
    if found is None:
        raise UsageError(f"{program} is not on PATH; install ParaView (Debian/Ubuntu: "
                         "apt-get install paraview python3-paraview) or pass --paraview DIR")
    return Path(found)


def probe(pvpython: Path, names=()) -> dict:
    """Ask ParaView's Python for its Python and VTK versions, its numpy and which of
    ``names`` it can import (found, not imported).

    Examples
    --------
    >>> from vesselvtk.cli.paraview import find_program, probe
    >>> probe(find_program("pvpython"), ["numpy"])["modules"]   # doctest: +SKIP
    {'numpy': True}
    """
    with tempfile.TemporaryDirectory() as tmp:
        script, out = Path(tmp) / "probe.py", Path(tmp) / "probe.json"
        script.write_text(f"NAMES = {list(names)!r}\nOUT = {str(out)!r}\n{_PROBE}")
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        res = subprocess.run([str(pvpython), str(script)], capture_output=True, text=True,
                             timeout=300, env=env)
        if not out.is_file():
            raise RuntimeError(f"{pvpython} could not run a Python script (exit status "
                               f"{res.returncode}): {(res.stderr or res.stdout)[-800:]}")
        info = json.loads(out.read_text())
    if not info.get("vtk"):
        raise RuntimeError(f"{pvpython}: its Python has no vtkmodules (is it ParaView?)")
    if not info.get("numpy"):
        raise RuntimeError(f"{pvpython}: its Python has no numpy (Debian: apt-get install "
                           "python3-numpy)")
    return info


def _vtk_tuple(version: str) -> tuple:
    parts = []
    for p in version.split(".")[:3]:
        digits = "".join(c for c in p if c.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


def _installed_version(dist: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def requirements(info: dict) -> list:
    """The pip requirements that ParaView's Python lacks, from :func:`probe`'s answer.

    Examples
    --------
    >>> from vesselvtk.cli.paraview import requirements
    >>> requirements({"vtk": "9.2.20230111", "modules": {"pyopencl": True, "pytools": True,
    ...     "pocl_binary_distribution": True, "scooby": True, "pooch": True, "packaging": True,
    ...     "requests": True, "urllib3": True, "idna": True, "charset_normalizer": True,
    ...     "certifi": True, "platformdirs": True, "typing_extensions": True,
    ...     "siphash24": True}})
    ['pyvista==0.48.4']
    """
    mods = info["modules"]
    reqs = []
    if not mods.get("pyvista"):
        mine = _installed_version("pyvista")
        if _vtk_tuple(info["vtk"]) < (9, 3, 1):
            reqs.append(f"pyvista=={PYVISTA_FOR_VTK92}")
        else:
            reqs.append(f"pyvista=={mine}" if mine else "pyvista")
    if not mods.get("pyopencl"):
        mine = _installed_version("pyopencl")
        reqs.append(f"pyopencl=={mine}" if mine else "pyopencl")
    if not mods.get("pocl_binary_distribution"):
        reqs.append("pocl-binary-distribution")
    for name in dict.fromkeys(_PYVISTA_DEPS + _PYOPENCL_DEPS):
        if not mods.get(name):
            reqs.append(_DIST.get(name, name))
    return reqs


_SITECUSTOMIZE = '''"""Made by `vesselvtk paraview`: Python 3.11 removed inspect.getargspec, which ParaView
5.11's Python-plugin loader (paraview.detail.pythonalgorithm) still imports."""
import inspect

if not hasattr(inspect, "getargspec"):
    inspect.getargspec = inspect.getfullargspec
'''


def _plugin_file() -> Path:
    here = Path(__file__).resolve()
    cand = here.parents[2] / "plugins" / "vesselvtk_plugin.py"
    if not cand.is_file():
        raise UsageError(f"the ParaView plugin is not at {cand} (it ships with the source "
                         "tree, not inside the package); run from a source checkout")
    return cand


def _link(target: Path, link: Path):
    if link.is_symlink() or link.exists():
        if link.is_symlink() and Path(os.readlink(link)) == target:
            return
        if link.is_dir() and not link.is_symlink():
            shutil.rmtree(link)
        else:
            link.unlink()
    link.symlink_to(target)


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on ``path`` (the ranks of an mpirun prepare once)."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def prepare(pvpython: Path, *, log=None) -> dict:
    """Make ParaView's Python able to import vesselvtk (see the module docstring); quick
    when already done. Returns ``{"site", "plugins", "info"}`` (folders and the probe).

    Examples
    --------
    >>> from vesselvtk.cli.paraview import find_program, prepare
    >>> prepare(find_program("pvpython"))["site"]        # doctest: +SKIP
    PosixPath('/root/.cache/vesselvtk/paraview-9.2.20230111-py3.11/site')
    """
    import vesselvtk

    pkg = Path(vesselvtk.__file__).resolve().parent
    plugin = _plugin_file()
    root = cache_root()
    key = f"{pvpython.resolve()}:{pvpython.resolve().stat().st_mtime_ns}:{pkg}:{_STAMP}"
    with _locked(root / "paraview.lock"):
        index = root / "paraview-index.json"
        known = json.loads(index.read_text()) if index.is_file() else {}
        folder = Path(known[key]) if key in known else None
        if folder is None or not (folder / "ready").is_file():
            names = ["pyvista", "pyopencl", "pocl_binary_distribution", *_PYVISTA_DEPS,
                     *_PYOPENCL_DEPS, "scipy", "matplotlib"]
            info = probe(pvpython, names)
            folder = root / f"paraview-{info['vtk']}-py{info['python']}"
            site = folder / "site"
            site.mkdir(parents=True, exist_ok=True)
            reqs = requirements(info)
            if reqs:
                cmd = [sys.executable, "-m", "pip", "install", "--quiet", "--upgrade",
                       "--target", str(site), "--no-deps", "--only-binary=:all:",
                       "--python-version", info["python"], "--implementation", "cp", *reqs]
                if log:
                    log(f"preparing ParaView's Python ({info['executable']}, VTK {info['vtk']}, "
                        f"numpy {info['numpy']}): pip install --target {site} {' '.join(reqs)}")
                res = subprocess.run(cmd, capture_output=True, text=True)
                if res.returncode != 0:
                    raise RuntimeError(f"pip could not install {' '.join(reqs)} for ParaView's "
                                       f"Python {info['python']}: {res.stderr[-1500:]}")
            (site / "sitecustomize.py").write_text(_SITECUSTOMIZE)
            (folder / "probe.json").write_text(json.dumps(info, indent=1))
            (folder / "ready").write_text("\n".join(reqs) + "\n")
            known[key] = str(folder)
            index.write_text(json.dumps(known, indent=1))
        info = json.loads((folder / "probe.json").read_text())
        site, plugins = folder / "site", folder / "plugins"
        _link(pkg, site / "vesselvtk")
        plugins.mkdir(exist_ok=True)
        _link(plugin, plugins / plugin.name)
    missing = [m for m in ("scipy", "matplotlib") if not info["modules"].get(m)]
    if missing and log:
        log(f"ParaView's Python has no {' or '.join(missing)}: the centerline merge and the "
            "convolution surface need scipy, the layout colours matplotlib (Debian: "
            "apt-get install python3-scipy python3-matplotlib)")
    return {"site": site, "plugins": plugins, "info": info}


def launch_environment(prepared: dict, env=None) -> dict:
    """The environment ParaView starts with: ``PYTHONPATH`` and ``PV_PLUGIN_PATH`` in front,
    ``VESSELVTK_PARAVIEW_SITE`` for the plugin.

    Examples
    --------
    >>> from vesselvtk.cli.paraview import launch_environment
    >>> env = launch_environment({"site": "/c/site", "plugins": "/c/plugins"}, {})
    >>> env["PYTHONPATH"], env["PV_PLUGIN_PATH"]
    ('/c/site', '/c/plugins')
    """
    env = dict(os.environ if env is None else env)
    site, plugins = str(prepared["site"]), str(prepared["plugins"])

    def front(name, value):
        old = env.get(name)
        env[name] = value if not old else value + os.pathsep + old

    front("PYTHONPATH", site)
    front("PV_PLUGIN_PATH", plugins)
    env["VESSELVTK_PARAVIEW_SITE"] = site
    env.pop("PYTHONHOME", None)
    return env


def cmd_paraview(args) -> int:
    exe = find_program(args.program, args.paraview)
    pvpython = exe if args.program == "pvpython" else find_program("pvpython", args.paraview
                                                                    or str(exe.parent))
    prepared = prepare(pvpython, log=lambda m: print(f"vesselvtk paraview: {m}", file=sys.stderr))
    env = launch_environment(prepared)
    if args.env:
        for name in ("PYTHONPATH", "PV_PLUGIN_PATH", "VESSELVTK_PARAVIEW_SITE"):
            print(f"export {name}={shlex.quote(env[name])}")
        return 0
    argv = [str(exe), *args.args]
    if (not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY") and not args.no_xvfb
            and shutil.which("xvfb-run")):
        argv = [shutil.which("xvfb-run"), "-a", "-s", "-screen 0 1920x1080x24", *argv]
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(argv[0], argv, env)
    return 0  # pragma: no cover (execve does not return)


def add_paraview_command(sub):
    """Register ``vesselvtk paraview`` on the sub-parsers ``sub`` of the main parser."""
    import argparse

    help_ = "start ParaView (pvpython, pvbatch, paraview) with the vesselvtk plugin loaded"
    p = sub.add_parser("paraview", help=help_, description=help_ + "; ARGS go to the program "
                       "(put -- before ARGS that start with -)")
    p.set_defaults(func=cmd_paraview)
    p.add_argument("program", nargs="?", choices=PROGRAMS, default="pvpython",
                   help="which ParaView program (default pvpython)")
    p.add_argument("args", nargs=argparse.REMAINDER, help="arguments for the program")
    p.add_argument("--paraview", metavar="DIR", help="ParaView's folder (or its bin/); "
                   "default: the programs on PATH")
    p.add_argument("--env", action="store_true",
                   help="prepare, then print the environment variables instead of starting")
    p.add_argument("--no-xvfb", action="store_true",
                   help="never wrap the program in xvfb-run when there is no DISPLAY")
    return p
