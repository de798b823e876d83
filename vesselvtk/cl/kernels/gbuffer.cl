/* gbuffer.cl -- the tracer's raw per-pixel buffers turned into the G-buffer arrays that
 * vesselvtk.render.trace.Tracer.gbuffer hands out, on the device, so that the host only
 * copies them (one work-item per pixel).
 *
 * The outputs are buffers that no G-buffer the caller still holds uses (the host hands
 * them out mapped, vesselvtk.cl.OutputPool), so the next frame never overwrites a kept one.
 * Background (segment < 0): depth 1, t +inf, position NaN, mask 0. dmin / contour_dmin at or
 * above BIG (no closest approach recorded): the distance and its t +inf, its point NaN; else
 * the point o + t d on the pixel's ray (local coordinates, world - origin), the ray built
 * from the frame's camera coefficients exactly as the tracer builds it (CAMERA_RAY of
 * trace.cl: cam[0..8] near-plane origin and its x, y steps, cam[9..17] direction and its
 * x, y steps).
 */
#include "vv_builtins.h"

/* positions in world coordinates: float64 where the device has it (POS_T double, the host
 * passes the origin), else float32 local coordinates that the host shifts */
#ifdef VV_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double POS_T;
#else
typedef float POS_T;
#endif

__kernel void gbuffer_finish(const int w, const int h, __global const float* cam,
                             const float big, const POS_T ox, const POS_T oy, const POS_T oz,
                             __global const int* segment, __global const float* depth_in,
                             __global const float* t_in, __global const float* pos_in,
                             __global const float* dmin_in, __global const float* dmin_t_in,
                             __global const float* cdmin_in, __global const float* ct_in,
                             __global const float* normal_in, __global const int* steps_in,
                             __global float* depth, __global float* t, __global POS_T* pos,
                             __global uchar* mask,
                             __global float* dmin, __global float* dmin_t,
                             __global POS_T* dmin_p,
                             __global float* cdmin, __global float* ct, __global POS_T* cp,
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
    pos[3 * k] = hit ? (POS_T)pos_in[3 * k] + ox : nan;
    pos[3 * k + 1] = hit ? (POS_T)pos_in[3 * k + 1] + oy : nan;
    pos[3 * k + 2] = hit ? (POS_T)pos_in[3 * k + 2] + oz : nan;
    for (int c = 0; c < 3; ++c) normal[3 * k + c] = normal_in[3 * k + c];

    const float x = 2.0f * ((float)i + 0.5f) / (float)w - 1.0f;
    const float y = 2.0f * ((float)j + 0.5f) / (float)h - 1.0f;
    VV_CAMERA_RAY(float, VV_SQRT1, cam, x, y, rx, ry, rz, dx, dy, dz)   /* local */

    /* a closest approach (distance D_IN at T_IN along the ray), or none recorded */
#define CLOSEST(D_IN, T_IN, D, TT, P) {                                                   \
    const float _d = (D_IN)[k], _t = (T_IN)[k];                                           \
    const int _ok = _d < big;                                                             \
    (D)[k] = _ok ? _d : inf;                                                              \
    (TT)[k] = _ok ? _t : inf;                                                             \
    (P)[3 * k] = _ok ? (POS_T)(rx + _t * dx) + ox : nan;                                  \
    (P)[3 * k + 1] = _ok ? (POS_T)(ry + _t * dy) + oy : nan;                              \
    (P)[3 * k + 2] = _ok ? (POS_T)(rz + _t * dz) + oz : nan; }
    CLOSEST(dmin_in, dmin_t_in, dmin, dmin_t, dmin_p)
    CLOSEST(cdmin_in, ct_in, cdmin, ct, cp)
#undef CLOSEST
}

/* CompositeTracer (vesselvtk.render.trace): the first hit of a union of fields is the
 * nearer of the parts' first hits. The vessel Tracer's buffers (depth t pos nrm seg dmin
 * dmin_t cdmin ct) take the solids' hit (SceneTracer with VV_SOLIDS_ONLY, labels <= -2)
 * where it is nearer; the closest approach (and the inner-contour minimum) is the smaller
 * of the two that lie before the ray's hit (1e38 = none, as the tracers write it). */
__kernel void combine_nearer(const int n, __global float* depth, __global float* t,
                             __global float* pos, __global float* nrm, __global int* seg,
                             __global float* dmin, __global float* dmin_t,
                             __global float* cdmin, __global float* ct,
                             __global const float* s_depth, __global const float* s_t,
                             __global const float* s_pos, __global const float* s_nrm,
                             __global const int* s_seg, __global const float* s_dmin,
                             __global const float* s_dmin_t, __global const float* s_cdmin,
                             __global const float* s_ct)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const float big = 1.0e38f;
    const int vs = seg[i], ss = s_seg[i];
    const float tv = vs >= 0 ? t[i] : big, ts = ss != -1 ? s_t[i] : big;
    const int solid = ss != -1 && ts < tv;
    if (solid) {
        depth[i] = s_depth[i]; t[i] = ts; seg[i] = ss;
        for (int c = 0; c < 3; ++c) {
            pos[3 * i + c] = s_pos[3 * i + c];
            nrm[3 * i + c] = s_nrm[3 * i + c];
        }
    }
    const float th = solid ? ts : tv;   /* the ray's hit (big: none) */
#define NEARER_BEFORE(D, DT, SD, SDT) {                                                  \
    float d = big, dt = big;                                                          \
    if (D[i] < big && DT[i] < th) { d = D[i]; dt = DT[i]; }                           \
    if (SD[i] < big && SDT[i] < th && SD[i] < d) { d = SD[i]; dt = SDT[i]; }          \
    D[i] = d; DT[i] = dt; }
    NEARER_BEFORE(dmin, dmin_t, s_dmin, s_dmin_t)
    NEARER_BEFORE(cdmin, ct, s_cdmin, s_ct)
#undef NEARER_BEFORE
}
