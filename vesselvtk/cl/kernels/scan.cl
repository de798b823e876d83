/* scan.cl: exclusive prefix sum of n uint counts by one work-item (on a CPU device this
 * beats pyopencl.scan's three launches for the cell and tile counts; see
 * vesselvtk.cl.Runtime.exclusive_scan). */
__kernel void serial_scan(__global const uint* cnt, __global uint* out, const int n)
{
    uint acc = 0;
    for (int i = 0; i < n; ++i) { const uint c = cnt[i]; out[i] = acc; acc += c; }
}
