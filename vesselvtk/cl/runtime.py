"""OpenCL context, queue, device choice and program cache (one per process and device).

Device choice, in this order: the ``device`` argument, the environment variable
``VESSELVTK_DEVICE`` (a case-insensitive substring of the platform or device name, or
``"P:D"`` platform and device indices as printed by :func:`list_devices`), else the first
GPU, else the first CPU device (PoCL from ``pip install pocl-binary-distribution``).

The queue has profiling enabled; :func:`profile_ms` turns events into milliseconds.
Kernel sources live in ``vesselvtk/cl/kernels/``; ``#include "x.h"`` lines naming a header
of that folder are inlined before building, so the build needs no include path.
"""

from __future__ import annotations

import functools
import os
import re
import threading
from collections.abc import Sequence
from importlib import resources

import numpy as np

__all__ = ["KernelBuildError", "DeviceMemoryError", "Runtime", "get_runtime", "kernel_source",
           "list_devices", "profile_ms", "available_memory", "gib", "OutputPool",
           "read_buffers"]

ENV_DEVICE = "VESSELVTK_DEVICE"
_NO_PLATFORM = ("no OpenCL platform found. Install the portable CPU driver with "
                "`pip install pocl-binary-distribution` (or a GPU vendor's OpenCL driver)")

_lock = threading.Lock()
_runtimes: dict = {}
_by_spec: dict = {}   # get_runtime's (device argument, $VESSELVTK_DEVICE) -> Runtime
_INCLUDE = re.compile(r'^[ \t]*#[ \t]*include[ \t]*"([^"]+)"[ \t]*$', re.M)


# OpenCL C scalar type names -> numpy dtypes, for Kernel.set_scalar_arg_dtypes
_SCALARS = {"char": np.int8, "uchar": np.uint8, "short": np.int16, "ushort": np.uint16,
            "int": np.int32, "uint": np.uint32, "long": np.int64, "ulong": np.uint64,
            "float": np.float32, "double": np.float64}


_ARG_DTYPES: dict = {}   # (program, kernel name) -> scalar dtypes, or None: the generic path
_INVOKERS: dict = {}     # (context, kernel name, arguments, dtypes) -> pyopencl's invoker


def _scalar_dtypes(cl, k):
    """The numpy dtype of each scalar argument of ``k`` (None for buffers, local memory,
    images), from its argument info; None where that is missing or an argument is a struct
    or vector (pyopencl's generic path)."""
    info = cl.kernel_arg_info
    private = cl.kernel_arg_address_qualifier.PRIVATE
    dtypes = []
    try:
        for i in range(k.num_args):
            tname = k.get_arg_info(i, info.TYPE_NAME).strip().rstrip("\x00")
            if k.get_arg_info(i, info.ADDRESS_QUALIFIER) != private or tname.endswith("*"):
                dtypes.append(None)  # a buffer, local memory or image
            elif tname in _SCALARS:
                dtypes.append(_SCALARS[tname])
            else:
                return None
    except cl.Error:  # built without -cl-kernel-arg-info, or not supported
        return None
    return tuple(dtypes)


def _set_scalar_dtypes(k, dtypes):
    """``k.set_scalar_arg_dtypes(dtypes)`` with pyopencl's generated invoker kept in this
    process: pyopencl's own cache of it is on disk only (``in_mem_cache_size=0``), so each
    kernel object pays a read and a ``compile`` of it. Falls back to pyopencl's call where
    its internals differ or a device needs its argument-count work-around."""
    key = (k.context.int_ptr, k.function_name, k.num_args, dtypes)
    inv = _INVOKERS.get(key)
    if inv is None:
        inv = False
        try:
            from pyopencl.characterize import has_struct_arg_count_bug
            from pyopencl.invoker import generate_enqueue_and_set_args

            devs = k.context.devices
            if hasattr(k, "_set_enqueue_and_set_args") and not any(
                    has_struct_arg_count_bug(d, k.context) for d in devs):
                inv = tuple(generate_enqueue_and_set_args(
                    k.function_name, len(dtypes), k.num_args, dtypes,
                    work_around_arg_count_bug=False, warn_about_arg_count_bug=False,
                    devs=devs))
        except (ImportError, TypeError, ValueError):  # another pyopencl: its own call
            inv = False
        _INVOKERS[key] = inv
    if inv:
        k._set_enqueue_and_set_args(*inv)
    else:
        k.set_scalar_arg_dtypes(list(dtypes))


class KernelBuildError(RuntimeError):
    """An OpenCL program failed to build; the message carries the compiler log."""


def _cl():
    try:
        import pyopencl as cl
    except ImportError as err:  # pragma: no cover - pyopencl is a dependency
        raise RuntimeError("pyopencl is not installed: `pip install pyopencl "
                           "pocl-binary-distribution`") from err
    return cl


def _platforms():
    cl = _cl()
    try:
        plats = cl.get_platforms()
    except cl.Error as err:
        raise RuntimeError(_NO_PLATFORM) from err
    if not plats:
        raise RuntimeError(_NO_PLATFORM)
    return plats


def _all_devices():
    cl = _cl()
    out = []
    for pi, plat in enumerate(_platforms()):
        try:
            devs = plat.get_devices()
        except cl.Error:
            continue
        for di, dev in enumerate(devs):
            out.append((pi, di, plat, dev))
    if not out:
        raise RuntimeError(_NO_PLATFORM)
    return out


def _is_gpu(dev):
    return bool(dev.type & _cl().device_type.GPU)


def _describe(pi, di, plat, dev):
    cl = _cl()
    kinds = [k for k in ("GPU", "CPU", "ACCELERATOR") if dev.type & getattr(cl.device_type, k)]
    return (f"[{pi}:{di}] {plat.name.strip()}: {dev.name.strip()} ({'/'.join(kinds) or 'other'}, "
            f"{dev.max_compute_units} compute units, {dev.global_mem_size / 2**30:.1f} GiB)")


def _default(devs):
    for item in devs:
        if _is_gpu(item[3]):
            return item
    cl = _cl()
    for item in devs:
        if item[3].type & cl.device_type.CPU:
            return item
    return devs[0]


def _select(spec=None):
    """Return ``(pi, di, platform, device)`` for a device spec (see module doc)."""
    devs = _all_devices()
    cl = _cl()
    if spec is None:
        spec = os.environ.get(ENV_DEVICE) or None
    if spec is None:
        return _default(devs)
    if isinstance(spec, cl.Device):
        for item in devs:
            if item[3] == spec:
                return item
        raise RuntimeError(f"OpenCL device {spec.name!r} not found")
    text = str(spec).strip()
    m = re.fullmatch(r"(\d+):(\d+)", text)
    if m:
        for item in devs:
            if (item[0], item[1]) == (int(m.group(1)), int(m.group(2))):
                return item
    low = text.lower()
    if low in ("gpu", "cpu"):
        for item in devs:
            if bool(_is_gpu(item[3])) == (low == "gpu") and (low == "gpu" or
                                                              item[3].type & cl.device_type.CPU):
                return item
    for item in devs:
        if low in item[2].name.lower() or low in item[3].name.lower():
            return item
    raise RuntimeError(f"no OpenCL device matches {text!r}; available:\n  "
                       + "\n  ".join(_describe(*d) for d in devs))


def list_devices():
    """The OpenCL devices this process sees, one string each; ``*`` marks the default.

    Examples
    --------
    >>> from vesselvtk.cl import list_devices
    >>> any(line.endswith(" *") for line in list_devices())
    True

    Raises
    ------
    RuntimeError
        If there is no OpenCL platform at all (the message says what to install).
    """
    devs = _all_devices()
    try:
        chosen = _select()
    except RuntimeError:
        chosen = None
    return [_describe(*d) + (" *" if chosen is not None and d[:2] == chosen[:2] else "")
            for d in devs]


@functools.lru_cache(maxsize=None)
def kernel_source(name):
    """Text of ``vesselvtk/cl/kernels/<name>`` with local ``#include "..."`` inlined
    (read once per process).

    Examples
    --------
    >>> from vesselvtk.cl import kernel_source
    >>> "SC_DIST" in kernel_source("sdf.cl")     # sphere_cone.h is inlined
    True
    """
    folder = resources.files("vesselvtk.cl").joinpath("kernels")

    def load(fname, seen):
        if fname in seen:
            return ""
        seen.add(fname)
        text = folder.joinpath(fname).read_text(encoding="utf-8")

        def repl(m):
            inc = m.group(1)
            if folder.joinpath(inc).is_file():
                return f"/* ---- {inc} ---- */\n" + load(inc, seen)
            return m.group(0)

        return _INCLUDE.sub(repl, text)

    return load(name, set())


class DeviceMemoryError(MemoryError, ValueError):
    """A request would not fit in host or device memory (or in a kernel's index range);
    raised before anything is allocated, with the size asked for and the limit."""


def gib(n: float) -> str:
    """``n`` bytes as text in GiB (``'1.5 GiB'``)."""
    return f"{n / 2**30:.1f} GiB"


def available_memory():
    """Bytes of host memory available now (MemAvailable), or None if unknown.

    Examples
    --------
    >>> from vesselvtk.cl import available_memory
    >>> available_memory() is None or available_memory() > 0
    True
    """
    try:
        with open("/proc/meminfo", "rb") as fh:
            text = fh.read()
        k = text.find(b"MemAvailable:")
        if k >= 0:
            return int(text[k + 13:text.index(b"kB", k)]) * 1024
    except (OSError, ValueError):
        pass
    return _free_memory()


def _free_memory():
    """Bytes of free host memory (MemFree, without the page cache that MemAvailable
    counts), or None if unknown."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def profile_ms(*events):
    """Sum of the device execution times (end - start) of the events, in milliseconds.

    An item may also be a pair ``(after, last)``: the time from the end of ``after`` to the
    end of ``last`` (for a stage of several launches made by a library, e.g. a scan).

    Examples
    --------
    >>> import numpy as np, pyopencl as cl
    >>> from vesselvtk.cl import get_runtime, profile_ms
    >>> rt = get_runtime()
    >>> buf = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, 4096)
    >>> ev = cl.enqueue_fill_buffer(rt.queue, buf, np.uint8(0), 0, 4096)
    >>> ev.wait(); profile_ms(ev) >= 0.0
    True
    """
    total = 0
    for ev in events:
        if ev is None:
            continue
        if isinstance(ev, tuple):
            first, last = ev
            last.wait()
            total += last.profile.end - first.profile.end
            continue
        ev.wait()
        total += ev.profile.end - ev.profile.start
    return total * 1e-6


#: The work-group shape of every launch by its number of dimensions (see :func:`nd_range`).
LOCAL_SIZE = {1: (256,), 2: (64, 4), 3: (16, 4, 4)}
#: A smaller 2D shape for kernels whose items differ much in cost: the tracers, where a tile
#: on a vessel costs many times one on the background and larger groups left a core idle
#: (S3 at 1000 x 700: 8.0 ms at 16 x 4, 11-12 ms at 64 x 4).
UNEVEN_LOCAL_SIZE = (16, 4)


def nd_range(global_size: Sequence[int], local_size: Sequence[int] | None = None
             ) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(global, local)`` sizes of a launch: one fixed work-group shape for each number of
    dimensions (:data:`LOCAL_SIZE`, or ``local_size``), the global size rounded up to a
    multiple of it. The kernel must return for the ids past its real extent.

    Why fixed: PoCL compiles a kernel anew for each work-group shape it runs, and with no
    local size it picks one that divides the global size, so each new image or level size
    cost seconds of compiles on its first frame (12-16 s for a frame at a new size,
    ``benchmarks/bench_resize.py``). With one shape, each kernel compiles once (and PoCL's
    disk cache keeps it).

    Examples
    --------
    >>> from vesselvtk.cl.runtime import nd_range
    >>> nd_range((801, 599))
    ((832, 600), (64, 4))
    >>> nd_range((1000,))
    ((1024,), (256,))
    """
    local = tuple(local_size or LOCAL_SIZE[len(global_size)])
    return tuple(-(-int(g) // l) * l for g, l in zip(global_size, local)), local


class Runtime:
    """One OpenCL context, profiling queue and program cache for one device.

    Use :func:`get_runtime` rather than the constructor: it keeps one per process.

    Attributes
    ----------
    context, queue, device : pyopencl objects
    is_cpu : bool
        True for a CPU device (host and device share memory).
    """

    def __init__(self, device_item):
        cl = _cl()
        self.platform_index, self.device_index, self.platform, self.device = device_item
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context,
                                     properties=cl.command_queue_properties.PROFILING_ENABLE)
        self.is_cpu = bool(self.device.type & cl.device_type.CPU)
        self._scan = None
        self._programs: dict = {}
        self._kernels: dict = {}
        self._named: dict = {}   # program(): (file name, options, portable) -> program
        self._plock = threading.Lock()

    @property
    def is_pocl(self) -> bool:
        """Whether kernels get PoCL's fast built-ins (``-DVV_POCL``, ``vv_builtins.h``;
        pocl-facts): True on PoCL unless ``VESSELVTK_CL_PORTABLE=1`` asks for the plain
        OpenCL C that GPUs get."""
        return ("portable computing language" in self.platform.name.lower()
                and os.environ.get("VESSELVTK_CL_PORTABLE", "") in ("", "0"))

    @property
    def description(self):
        """One line naming the platform and the device."""
        return _describe(self.platform_index, self.device_index, self.platform, self.device)

    def build(self, source, options=()):
        """Build (once per process) an OpenCL program from source text; on PoCL with
        ``-DVV_POCL`` added (the fast built-ins of ``kernels/vv_builtins.h``).

        Raises
        ------
        KernelBuildError
            With the compiler log, if the build fails.
        """
        cl = _cl()
        # -cl-kernel-arg-info: the kernels' declared argument types (see new_kernel)
        options = (tuple(str(o) for o in options) + (("-DVV_POCL",) if self.is_pocl else ())
                   + ("-cl-kernel-arg-info",))
        key = (source, options)
        with self._plock:
            prg = self._programs.get(key)
            if prg is None:
                try:
                    prg = cl.Program(self.context, source).build(options=list(options))
                except cl.RuntimeError as err:  # pyopencl's message carries the build log
                    raise KernelBuildError(f"OpenCL build failed on {self.device.name.strip()} "
                                           f"(options {' '.join(options)}):\n{err}") from err
                self._programs[key] = prg
        return prg

    def kernel(self, program, name):
        """A cached :meth:`new_kernel` of ``program`` (one object per name, so the kernel
        is not re-created on every call)."""
        key = (id(program), name)
        k = self._kernels.get(key)
        if k is None:
            k = self._kernels[key] = (self.new_kernel(program, name), program)
        return k[0]

    @staticmethod
    def new_kernel(program, name):
        """A new :class:`pyopencl.Kernel` whose scalar arguments have their declared dtypes
        (from the program's argument info): pyopencl then packs them in its generated
        invoker, 0.2 us an argument, where each untyped numpy scalar costs a
        ``clSetKernelArg`` of about 10 us through pyopencl's generic path (a kernel with
        20 scalars: 240 -> 14 us an enqueue). Python ints and floats are accepted too.
        A kernel whose argument info is missing, or has a struct or vector argument,
        keeps pyopencl's generic path. The argument types of a (program, name) and the
        invoker of a signature are looked up once a process (pyopencl reads its invoker
        from a disk cache and compiles it again for every kernel object, about 0.5 ms:
        a new FramePipeline makes ~100 kernels).

        Examples
        --------
        >>> from vesselvtk.cl import get_runtime
        >>> rt = get_runtime()
        >>> k = rt.new_kernel(rt.program("runtime.cl"), "serial_scan")
        >>> k.function_name, k.num_args
        ('serial_scan', 3)
        """
        cl = _cl()
        k = cl.Kernel(program, name)
        key = (program, name)
        if key not in _ARG_DTYPES:
            _ARG_DTYPES[key] = _scalar_dtypes(cl, k)
        dtypes = _ARG_DTYPES[key]
        if dtypes is not None:
            _set_scalar_dtypes(k, dtypes)
        return k

    def program(self, name, options=()):
        """Build (once per process) ``kernels/<name>`` with ``options`` (e.g. ``-DN=4``)."""
        key = (name, tuple(options), os.environ.get("VESSELVTK_CL_PORTABLE", ""))
        prg = self._named.get(key)
        if prg is None:
            prg = self._named[key] = self.build(kernel_source(name), options)
        return prg

    def check_memory(self, what: str, total: int, largest: int = 0,
                     error: type = DeviceMemoryError, hint: str = "") -> None:
        """Raise ``error`` (a :class:`DeviceMemoryError` by default) naming ``what`` when
        ``total`` bytes would not fit in the host's available memory (80 %) or the device's
        (90 %), or a single buffer of ``largest`` bytes exceeds the device's largest
        allocation. Call it before allocating. ``hint`` ends the message (what to change).

        Examples
        --------
        >>> from vesselvtk.cl import get_runtime, DeviceMemoryError
        >>> try:
        ...     get_runtime().check_memory("a 200000 x 200000 image", 2**45, 2**44)
        ... except DeviceMemoryError as err:
        ...     print(str(err).split(",")[0])
        a 200000 x 200000 image needs 32768.0 GiB
        """
        where = f"{what} needs {gib(total)}"
        tail = f"; {hint}" if hint else ""
        # free memory (1 us, a lower bound of MemAvailable) settles the common case before
        # /proc/meminfo is read (25 us)
        avail = _free_memory()
        if avail is None or total > 0.8 * avail:
            avail = available_memory()
        if avail is not None and total > 0.8 * avail:
            raise error(f"{where}, but only {gib(avail)} of memory is available{tail}")
        dev = self.device
        if total > 0.9 * dev.global_mem_size or largest > dev.max_mem_alloc_size:
            raise error(f"{where}, more than the device {dev.name.strip()!r} allows "
                        f"({gib(dev.global_mem_size)}, at most {gib(dev.max_mem_alloc_size)} "
                        f"per buffer){tail}")

    def zero(self, buf, nbytes: int, wait_for=None):
        """Enqueue setting the first ``nbytes`` of ``buf`` to zero; returns the last event.

        A kernel (``kernels/runtime.cl``, 64 bytes a work-item) for the whole 64-byte words and
        ``enqueue_fill_buffer`` for the rest: PoCL fills on one thread, the kernel on every
        core (252 MB of fresh memory on 2 cores: 117 ms against 225).

        Examples
        --------
        >>> import numpy as np, pyopencl as cl
        >>> from vesselvtk.cl import get_runtime
        >>> rt = get_runtime()
        >>> buf = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
        ...                 hostbuf=np.ones(100, np.float32))
        >>> rt.zero(buf, 400).wait()
        >>> out = np.empty(100, np.float32); _ = cl.enqueue_copy(rt.queue, out, buf)
        >>> float(out.max())
        0.0
        """
        cl = _cl()
        n16, tail = divmod(int(nbytes), 64)
        ev = None
        if n16:
            glob, loc = nd_range((n16,))
            ev = self.kernel(self.program("runtime.cl"), "zero16")(
                self.queue, glob, loc, buf, n16, wait_for=wait_for)
        if tail:
            ev = cl.enqueue_fill_buffer(self.queue, buf, np.uint8(0), 64 * n16, tail,
                                        wait_for=None if ev is not None else wait_for)
        return ev

    def exclusive_scan(self, counts, offsets, n):
        """Enqueue the exclusive prefix sum of the first ``n`` entries of ``counts`` into
        ``offsets`` (uint32 ``pyopencl.array`` arrays on this queue, or buffers); returns
        the event.

        ``pyopencl.scan`` on a GPU; on a CPU device one work-item (``kernels/runtime.cl``),
        which beats pyopencl.scan's three launches for the cell and tile counts here
        (0.07 vs 0.28 ms at 128^3 cells, 0.19 vs 0.84 ms at 256^3).

        Examples
        --------
        >>> import numpy as np, pyopencl.array as cla
        >>> from vesselvtk.cl import get_runtime
        >>> rt = get_runtime()
        >>> c = cla.to_device(rt.queue, np.array([3, 1, 2], np.uint32))
        >>> o = cla.empty(rt.queue, 3, np.uint32)
        >>> rt.exclusive_scan(c, o, 3).wait(); o.get().tolist()
        [0, 3, 4]
        """
        if self._scan is None:
            self._scan = False
            if not self.is_cpu:
                try:
                    from pyopencl.scan import GenericScanKernel
                except ImportError:  # pyopencl's scan needs mako: the serial scan instead
                    pass
                else:
                    self._scan = GenericScanKernel(
                        self.context, np.uint32,
                        arguments="__global const uint *cnt, __global uint *out",
                        input_expr="cnt[i]", scan_expr="a+b", neutral="0",
                        output_statement="out[i] = prev_item;")
        if self._scan:
            import pyopencl.array as cla

            counts, offsets = (x if isinstance(x, cla.Array) else
                               cla.Array(self.queue, n, np.uint32, data=x)
                               for x in (counts, offsets))
            return self._scan(counts, offsets, size=n, queue=self.queue)
        return self.kernel(self.program("runtime.cl"), "serial_scan")(
            self.queue, (1,), (1,), getattr(counts, "data", counts),
            getattr(offsets, "data", offsets), np.int32(n))


def get_runtime(device=None):
    """The process-wide :class:`Runtime` for ``device`` (created on first use).

    Parameters
    ----------
    device : str, int-pair string "P:D", pyopencl.Device or None
        None: the ``VESSELVTK_DEVICE`` environment variable, else the first GPU, else the
        CPU device.

    Examples
    --------
    >>> from vesselvtk.cl import get_runtime
    >>> rt = get_runtime()
    >>> rt is get_runtime()          # one per process and device
    True
    """
    spec = (device, os.environ.get(ENV_DEVICE)) if device is None or isinstance(device, str) \
        else None
    rt = _by_spec.get(spec) if spec is not None else None
    if rt is not None:  # the common call: no device scan
        return rt
    item = _select(device)
    key = item[:2]
    with _lock:
        rt = _runtimes.get(key)
        if rt is None:
            rt = Runtime(item)
            _runtimes[key] = rt
        if spec is not None:
            _by_spec[spec] = rt
    return rt


def read_buffers(queue, buffers: dict, fields, n: int, names=None, wait_for=None) -> dict:
    """Copy named device buffers back into new numpy arrays, all enqueued before one finish.

    ``fields``: ``(name, dtype, components)`` triples; a buffer holds ``n`` elements of
    ``components`` values (the arrays are ``(n,)`` or ``(n, components)``). ``names``: only
    these (default all of ``fields``). ``wait_for``: events the copies wait for.

    Examples
    --------
    >>> import numpy as np, pyopencl as cl
    >>> from vesselvtk.cl import get_runtime, read_buffers
    >>> rt = get_runtime()
    >>> b = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
    ...               hostbuf=np.arange(6, dtype=np.float32))
    >>> read_buffers(rt.queue, {"p": b}, [("p", np.float32, 3)], 2)["p"].tolist()
    [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]
    """
    cl = _cl()
    out = {}
    for name, dt, k in fields:
        if names is not None and name not in names:
            continue
        arr = np.empty((n, k) if k > 1 else n, dt)
        cl.enqueue_copy(queue, arr, buffers[name], wait_for=wait_for, is_blocking=False)
        out[name] = arr
    queue.finish()
    return out


class OutputPool:
    """Host-visible device buffers for a one-shot function's outputs, handed out as mapped
    numpy arrays and reused once the caller holds none of an earlier hand-out's arrays.

    Fresh memory costs a page fault per 4 KiB page on first touch (tens of ms for a
    1024^2 G-buffer); a caller that drops last frame's result before or while asking for
    the next gets the same memory again. ``specs``: ``(name, dtype, shape)`` per output.

    Examples
    --------
    >>> import numpy as np
    >>> from vesselvtk.cl import OutputPool, get_runtime
    >>> pool = OutputPool(get_runtime(), [("a", np.float32, (4,))])
    >>> bufs = pool.acquire()
    >>> out = pool.hand_out(bufs)
    >>> out["a"].shape
    (4,)
    """

    def __init__(self, runtime, specs, keep: int = 3):
        self.runtime = runtime
        self.specs = [(name, np.dtype(dt), tuple(int(v) for v in shape))
                      for name, dt, shape in specs]
        self.keep = int(keep)
        self._sets: list = []  # [buffers dict, list of weakrefs to the mapped arrays]

    def acquire(self) -> dict:
        """A set of buffers (name -> pyopencl.Buffer) no earlier result still uses."""

        cl = _cl()
        for entry in self._sets:
            if all(ref() is None for ref in entry[1]):
                entry[1] = []
                return entry[0]
        mf = cl.mem_flags
        bufs = {name: cl.Buffer(self.runtime.context, mf.READ_WRITE | mf.ALLOC_HOST_PTR,
                                max(1, dt.itemsize * int(np.prod(shape))))
                for name, dt, shape in self.specs}
        self._sets.append([bufs, []])
        if len(self._sets) > self.keep:  # the caller keeps many results: forget the oldest
            self._sets.pop(0)
        return bufs

    def hand_out(self, bufs: dict, wait_for=None) -> dict:
        """Map ``bufs`` (from :meth:`acquire`, after the kernels that write them: waits for
        ``wait_for``) and return name -> numpy array; the set is reused when all of them,
        and every view of them, are gone."""
        import weakref

        cl = _cl()
        q = self.runtime.queue
        out, refs = {}, []
        for name, dt, shape in self.specs:
            mapped, _ = cl.enqueue_map_buffer(q, bufs[name], cl.map_flags.READ, 0, shape, dt,
                                              wait_for=wait_for, is_blocking=False)
            refs.append(weakref.ref(mapped))
            out[name] = mapped.view()   # views keep `mapped` (and the mapping) alive
        q.finish()
        for entry in self._sets:
            if entry[0] is bufs:
                entry[1] = refs
        return out
