/* fill.cl: zero a buffer, one float16 (64 bytes) a work-item (vesselvtk.cl.Runtime.zero).
 * PoCL's clEnqueueFillBuffer fills on one thread; as a kernel the stores (and the page
 * faults of fresh memory) spread over every core. */
__kernel void zero16(__global float16* a, const int n)
{
    const int i = get_global_id(0);
    if (i < n) a[i] = (float16)(0.0f);
}
