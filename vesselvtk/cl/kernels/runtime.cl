/* runtime.cl: the kernels of vesselvtk.cl.Runtime itself, one program (each PoCL build
 * costs ~150 ms on a cold cache, whatever its size).
 *
 * serial_scan: exclusive prefix sum of n uint counts by one work-item (on a CPU device this
 * beats pyopencl.scan's three launches for the cell and tile counts; Runtime.exclusive_scan).
 */
__kernel void serial_scan(__global const uint* cnt, __global uint* out, const int n)
{
    uint acc = 0;
    for (int i = 0; i < n; ++i) { const uint c = cnt[i]; out[i] = acc; acc += c; }
}

/* zero16: zero a buffer, one float16 (64 bytes) a work-item (Runtime.zero). PoCL's
 * clEnqueueFillBuffer fills on one thread; as a kernel the stores (and the page faults of
 * fresh memory) spread over every core. */
__kernel void zero16(__global float16* a, const int n)
{
    const int i = get_global_id(0);
    if (i < n) a[i] = (float16)(0.0f);
}
