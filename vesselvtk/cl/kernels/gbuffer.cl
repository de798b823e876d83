/* gbuffer.cl -- the tracer's raw per-pixel buffers turned into the G-buffer arrays that
 * vesselvtk.render.trace.Tracer.gbuffer hands out, on the device, so that the host only
 * copies them (one work-item per pixel).
 *
 * Every output is a fresh buffer of this frame (the host hands it out mapped, so a
 * G-buffer the user keeps is not overwritten by the next frame).
 * Background (segment < 0): depth 1, t +inf, position NaN, mask 0. dmin / contour_dmin at or
 * above BIG (no closest approach recorded): the distance and its t +inf, its point NaN; else
 * the point o + t d on the pixel's ray (local coordinates, world - origin), the ray built
 * from the frame's camera coefficients exactly as the tracer builds it (CAMERA_RAY of
 * trace.cl: cam[0..8] near-plane origin and its x, y steps, cam[9..17] direction and its
 * x, y steps).
 */
#include "vv_builtins.h"

__kernel void gbuffer_finish(const int w, const int h, __global const float* cam,
                             const float big,
                             __global const int* segment, __global const float* depth_in,
                             __global const float* t_in, __global const float* pos_in,
                             __global const float* dmin_in, __global const float* dmin_t_in,
                             __global const float* cdmin_in, __global const float* ct_in,
                             __global const float* normal_in, __global const int* steps_in,
                             __global float* depth, __global float* t, __global float* pos,
                             __global uchar* mask,
                             __global float* dmin, __global float* dmin_t,
                             __global float* dmin_p,
                             __global float* cdmin, __global float* ct, __global float* cp,
                             __global float* normal, __global int* seg_out,
                             __global int* steps)
{
    const int i = get_global_id(0), j = get_global_id(1);
    if (i >= w || j >= h) return;
    const int k = i + w * j;
    const float nan = __builtin_nanf("");
    const float inf = __builtin_inff();
    const int hit = segment[k] >= 0;
    depth[k] = hit ? depth_in[k] : 1.0f;
    t[k] = hit ? t_in[k] : inf;
    mask[k] = (uchar)hit;
    seg_out[k] = segment[k];
    steps[k] = steps_in[k];
    for (int c = 0; c < 3; ++c) {
        pos[3 * k + c] = hit ? pos_in[3 * k + c] : nan;
        normal[3 * k + c] = normal_in[3 * k + c];
    }

    const float x = 2.0f * ((float)i + 0.5f) / (float)w - 1.0f;
    const float y = 2.0f * ((float)j + 0.5f) / (float)h - 1.0f;
    const float ox = cam[0] + x * cam[3] + y * cam[6];
    const float oy = cam[1] + x * cam[4] + y * cam[7];
    const float oz = cam[2] + x * cam[5] + y * cam[8];
    float dx = cam[9] + x * cam[12] + y * cam[15];
    float dy = cam[10] + x * cam[13] + y * cam[16];
    float dz = cam[11] + x * cam[14] + y * cam[17];
    const float in = 1.0f / VV_SQRT1(dx * dx + dy * dy + dz * dz);
    dx *= in; dy *= in; dz *= in;

    const float dm = dmin_in[k], tm = dmin_t_in[k];
    const int ok = dm < big;
    dmin[k] = ok ? dm : inf;
    dmin_t[k] = ok ? tm : inf;
    dmin_p[3 * k] = ok ? ox + tm * dx : nan;
    dmin_p[3 * k + 1] = ok ? oy + tm * dy : nan;
    dmin_p[3 * k + 2] = ok ? oz + tm * dz : nan;

    const float cd = cdmin_in[k], tc = ct_in[k];
    const int okc = cd < big;
    cdmin[k] = okc ? cd : inf;
    ct[k] = okc ? tc : inf;
    cp[3 * k] = okc ? ox + tc * dx : nan;
    cp[3 * k + 1] = okc ? oy + tc * dy : nan;
    cp[3 * k + 2] = okc ? oz + tc * dz : nan;
}
