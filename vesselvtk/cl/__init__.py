"""OpenCL runtime of vesselvtk: one context and queue per process, a program cache,
kernel sources under ``kernels/`` and event profiling.

Nothing here touches OpenCL at import time; the context is created on first use.

Examples
--------
>>> from vesselvtk import cl
>>> cl.list_devices()                                 # doctest: +SKIP
['[0:0] Portable Computing Language: pthread-Intel(R) Xeon(R) Processor (CPU, 2 compute units, 21.5 GiB) *']
>>> rt = cl.get_runtime()                             # doctest: +SKIP
>>> prg = rt.program("sdf.cl")                        # doctest: +SKIP
"""

from .runtime import (LOCAL_SIZE, UNEVEN_LOCAL_SIZE, DeviceMemoryError, KernelBuildError,
                      OutputPool, Runtime, available_memory, get_runtime, gib, kernel_source,
                      list_devices, nd_range, profile_ms, read_buffers)

__all__ = ["KernelBuildError", "DeviceMemoryError", "Runtime", "get_runtime", "kernel_source",
           "list_devices", "profile_ms", "available_memory", "gib", "OutputPool",
           "read_buffers", "nd_range", "LOCAL_SIZE", "UNEVEN_LOCAL_SIZE"]
