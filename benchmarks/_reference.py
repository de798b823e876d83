"""A fixed float16 kernel whose time shows the machine's current speed (it drifts 2-3x here).

Benchmarks time it beside their own kernels and print ratios to it.
"""

import numpy as np

_REF_SRC = """
__kernel void ref(__global float16* out) {
    const int i = get_global_id(0);
    float16 v = (float16)(i), a = (float16)(0.0f);
    for (int k = 0; k < 512; ++k) { a = a * 0.999f + v; v = v + 1.0f; }
    out[i] = a;
}"""


def reference_ms(rt=None, n=1 << 12, reps=5):
    """Median kernel time (ms) of the reference kernel on ``rt`` (default runtime)."""
    import pyopencl as cl

    from vesselvtk.cl import get_runtime, profile_ms

    rt = rt or get_runtime()
    k = rt.kernel(rt.build(_REF_SRC), "ref")
    buf = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, 64 * n)
    return float(np.median([profile_ms(k(rt.queue, (n,), None, buf)) for _ in range(reps)]))


def timed_builds(build, repeat):
    """Build once to warm up (kernel compiles), then ``repeat`` times: the last object, the
    median wall time (ms, the build plus its ``.volume``) and the median of each of its
    ``timings`` (ms)."""
    import time

    build().volume
    walls, times = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        obj = build()
        vol = obj.volume
        walls.append(time.perf_counter() - t0)
        times.append(obj.timings)
        del vol
    med = {k: float(np.median([t[k] for t in times])) for k in times[0]}
    return obj, float(np.median(walls)) * 1e3, med


def write_results(name, data):
    """Write ``data`` as benchmarks/results/<name>.json; returns the path."""
    import json
    from pathlib import Path

    out = Path(__file__).resolve().parent / "results" / f"{name}.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(data, indent=1))
    return out
