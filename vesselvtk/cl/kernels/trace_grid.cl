/* trace_grid.cl -- the tracer's own fine cell lists, built once per SkeletonSDF on the device
 * from the SDF's coarse lists (see render/trace.py, kernel "grid").
 *
 * Fine cells of 2^3 voxels: cell f = (fx, fy, fz) holds voxels 2f .. 2f + 1 per axis, box
 * [2f - 0.5, 2f + 1.5] voxels, centre c' = (2f + 0.5) h, half diagonal |h| (the voxel diagonal).
 * Its parent coarse cell (4^3 voxels, centre (4 (f >> 1) + 1.5) h) is |h| away from c' and
 * lists every segment within T of its centre, so it lists every segment within TF = T - |h|
 * of c' (1-Lipschitz): the fine list is exactly {e : d_e(c') <= TF}, SORTED by d_e(c')
 * (int2 entries: segment index, float bits of d_e(c')). For any point p and any prefix of the
 * sorted list ending before entry k, every segment not evaluated has d_e(p) >= d_k - |p - c'|
 * (or TF - |p - c'| after the last entry): the tracer stops a list as soon as that bound is
 * no smaller than the distance it already has, so it evaluates few segments per list.
 */
#include "sphere_cone.h"

#define FK 2  /* fine cell edge in voxels */
#define FK_C (0.5f * (FK - 1))

#define FINE_SETUP()                                                                      \
    const int f = get_global_id(0);                                                       \
    if (f >= nfx * nfy * nfz) return;                                                     \
    const int fz = f / (nfx * nfy), fr = f - fz * nfx * nfy;                              \
    const int fy = fr / nfx, fx = fr - fy * nfx;                                          \
    const int c = ((FK * fx) >> 2) + ncx * (((FK * fy) >> 2) + ncy * ((FK * fz) >> 2));  \
    const float px = (FK * fx + FK_C) * hx, py = (FK * fy + FK_C) * hy;                   \
    const float pz = (FK * fz + FK_C) * hz;                                               \
    const uint kb = offsets[c + 1]

__kernel void fine_count(__global const float16* segs, __global const uint* offsets,
                         __global const int* lists, const int ncx, const int ncy,
                         const int nfx, const int nfy, const int nfz,
                         const float hx, const float hy, const float hz, const float TF,
                         __global uint* cnt, __global float* dmin)
{
    FINE_SETUP();
    uint n = 0;
    float m = VV_BIG;
    for (uint k = offsets[c]; k < kb; ++k) {
        const float16 S = segs[lists[k]];
        float d;
        SC_DIST(float, int, VV_SQRT1, S, px, py, pz, d);
        n += d <= TF ? 1u : 0u;
        m = d <= TF && d < m ? d : m;
    }
    cnt[f] = n;
    dmin[f] = m;
}

__kernel void fine_fill(__global const float16* segs, __global const uint* offsets,
                        __global const int* lists, const int ncx, const int ncy,
                        const int nfx, const int nfy, const int nfz,
                        const float hx, const float hy, const float hz, const float TF,
                        __global const uint* foff, __global int2* flists)
{
    FINE_SETUP();
    const uint base = foff[f];
    uint n = 0;
    for (uint k = offsets[c]; k < kb; ++k) {
        const int r = lists[k];
        const float16 S = segs[r];
        float d;
        SC_DIST(float, int, VV_SQRT1, S, px, py, pz, d);
        if (d <= TF) {  /* insertion sort by d (lists are short) */
            uint j = n;
            while (j > 0 && as_float(flists[base + j - 1].y) > d) {
                flists[base + j] = flists[base + j - 1];
                --j;
            }
            flists[base + j] = (int2)(r, as_int(d));
            ++n;
        }
    }
}

/* Per-frame tile culling (kernel option cull, render/trace.py): one work-item per segment.
 * Its bounding sphere (centre a + s/2 e, radius s/2 + ra: it holds both spheres and the cone
 * between them) is inflated by BAND pixel footprints (at the far side of the sphere, rays
 * at most KEDGE times longer than their view depth) and projected through its bounding
 * cube's 8 corners (the projection of a convex set lies in the hull of the projected corners
 * when all of them are in front of the eye; otherwise every tile is covered). Every 4x4 tile
 * whose pixel centres may fall inside gets tile_t = min(tile_t, z - R) with z the sphere
 * centre's view depth past the near plane: a ray of the tile reaches a point of view depth
 * z' only at t >= z', so no ray of the tile meets the inflated sphere before tile_t. A tile
 * left at VV_BIG meets no inflated sphere at all: its rays stay farther than the band from
 * every surface (background, dmin above the band).
 * C: [0..3] view-depth row (local coordinates, 0 on the near plane), [4] KEDGE,
 * [5] FP0, [6] FP1 (the tracer's pixel footprint FP0 + FP1 t), [8..11] [12..15] [16..19]
 * rows 0, 1 and 3 of the local view-projection matrix. */

/* Tiles whose pixel centres may see the sphere (cx cy cz, R): TX0..TX1 x TY0..TY1, OK = 0
 * if none. */
#define TILE_RANGE(R, TX0, TX1, TY0, TY1, OK) do {                                         \
    float xlo = VV_BIG, xhi = -VV_BIG, ylo = VV_BIG, yhi = -VV_BIG;                       \
    int all = 0;                                                                          \
    for (int q = 0; q < 8; ++q) {                                                         \
        const float px = cx + ((q & 1) ? (R) : -(R)), py = cy + ((q & 2) ? (R) : -(R));   \
        const float pz = cz + ((q & 4) ? (R) : -(R));                                     \
        const float X = C[8] * px + C[9] * py + C[10] * pz + C[11];                       \
        const float Y = C[12] * px + C[13] * py + C[14] * pz + C[15];                     \
        const float W = C[16] * px + C[17] * py + C[18] * pz + C[19];                     \
        if (!(W > 1e-6f)) { all = 1; break; }                                             \
        const float iw = 1.0f / W;                                                        \
        const float xn = X * iw, yn = Y * iw;  /* (no fmin/fmax: out-of-line in PoCL) */  \
        xlo = xn < xlo ? xn : xlo; xhi = xn > xhi ? xn : xhi;                             \
        ylo = yn < ylo ? yn : ylo; yhi = yn > yhi ? yn : yhi;                             \
    }                                                                                     \
    OK = 1; TX0 = 0; TX1 = ntx - 1; TY0 = 0; TY1 = nty - 1;                               \
    if (!all) {  /* pixel i's centre has NDC x = 2 (i + 0.5) / w - 1 */                   \
        const float i0 = VV_CEIL1(0.5f * (xlo + 1.0f) * w - 0.5f);                         \
        const float i1 = VV_FLOOR1(0.5f * (xhi + 1.0f) * w - 0.5f);                        \
        const float j0 = VV_CEIL1(0.5f * (ylo + 1.0f) * h - 0.5f);                         \
        const float j1 = VV_FLOOR1(0.5f * (yhi + 1.0f) * h - 0.5f);                        \
        if (i1 < 0.0f || j1 < 0.0f || i0 > (float)(w - 1) || j0 > (float)(h - 1) ||       \
            i0 > i1 || j0 > j1) OK = 0;                                                   \
        TX0 = i0 > 0.0f ? (int)i0 / 4 : 0;                                                \
        TY0 = j0 > 0.0f ? (int)j0 / 4 : 0;                                                \
        TX1 = i1 < (float)(w - 1) ? (int)i1 / 4 : ntx - 1;                                \
        TY1 = j1 < (float)(h - 1) ? (int)j1 / 4 : nty - 1;                                \
    }                                                                                     \
} while (0)

/* The segment's bounding sphere, its view depth z and its inflated radius R (see above). */
#define CULL_SPHERE()                                                                     \
    const float16 S = segs[k];                                                            \
    const float hs = 0.5f * S.s6;                                                         \
    const float cx = S.s0 + hs * S.s3, cy = S.s1 + hs * S.s4, cz = S.s2 + hs * S.s5;      \
    const float z = C[0] * cx + C[1] * cy + C[2] * cz + C[3];                             \
    const float R0 = hs + S.s7;                                                           \
    const float zf = z + R0 > 0.0f ? z + R0 : 0.0f;                                       \
    const float b1 = BAND * (C[5] + C[6] * C[4] * zf);                                    \
    const float R = R0 + BAND * (C[5] + C[6] * C[4] * (zf + b1));                         \
    const int ntx = (w + 3) / 4, nty = (h + 3) / 4;                                       \
    const float tz = z - R > 0.0f ? z - R : 0.0f;                                         \
    const int tv = as_int(tz)  /* non-negative floats order like their bits */

__kernel void tile_cull(__global const float16* segs, const int nseg, __constant float* C,
                        const int w, const int h, const float BAND, __global int* tile_t)
{
    const int k = get_global_id(0);
    if (k >= nseg) return;
    CULL_SPHERE();
    if (z + R < 0.0f) return;  /* behind the near plane */
    int tx0, tx1, ty0, ty1, ok;
    TILE_RANGE(R, tx0, tx1, ty0, ty1, ok);
    if (!ok) return;
    for (int ty = ty0; ty <= ty1; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx)
            atomic_min(tile_t + tx + ntx * ty, tv);
}

/* The tiles' segment bins for the ray-casting kernel (Tracer kernel "cast"), exact and in
 * three passes: tile_count counts the segments whose inflated sphere covers each tile (one
 * atomic a tile and segment), Runtime.exclusive_scan turns the counts into offsets
 * (bins of tile t are bins[offsets[t] .. offsets[t + 1]]), tile_fill stores each segment
 * there (counting the counts back down), as k where its bare sphere (no band) also covers
 * the tile and as ~k (negative) where only the band does (those matter for dmin /
 * contour_dmin only). The order inside a bin follows the atomics; the tracer breaks ties by
 * segment index, so pictures do not depend on it. */
__kernel void tile_count(__global const float16* segs, const int nseg, __constant float* C,
                         const int w, const int h, const float BAND, __global uint* count)
{
    const int k = get_global_id(0);
    if (k >= nseg) return;
    CULL_SPHERE();
    (void)tv;
    if (z + R < 0.0f) return;
    int tx0, tx1, ty0, ty1, ok;
    TILE_RANGE(R, tx0, tx1, ty0, ty1, ok);
    if (!ok) return;
    for (int ty = ty0; ty <= ty1; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx)
            atomic_inc(count + tx + ntx * ty);
}

__kernel void tile_fill(__global const float16* segs, const int nseg, __constant float* C,
                        const int w, const int h, const float BAND,
                        __global const uint* offsets, __global uint* count, __global int* bins)
{
    const int k = get_global_id(0);
    if (k >= nseg) return;
    CULL_SPHERE();
    (void)tv;
    if (z + R < 0.0f) return;
    int tx0, tx1, ty0, ty1, ok, bx0, bx1, by0, by1, bok;
    TILE_RANGE(R, tx0, tx1, ty0, ty1, ok);
    if (!ok) return;
    TILE_RANGE(R0, bx0, bx1, by0, by1, bok);
    for (int ty = ty0; ty <= ty1; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx) {
            const int t = tx + ntx * ty;
            const uint slot = offsets[t] + atomic_dec(count + t) - 1u;
            const int bare = bok & (tx >= bx0) & (tx <= bx1) & (ty >= by0) & (ty <= by1);
            bins[slot] = bare ? k : ~k;
        }
}
