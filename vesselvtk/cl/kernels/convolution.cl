/* convolution.cl -- convolution-surface field of a vessel skeleton (Oeltze & Preim,
 * "Visualization of Anatomic Tree Structures with Convolution Surfaces", VisSym 2004;
 * IEEE TMI 24(4), 2005), with the closed-form line integral of a Gaussian (Bloomenthal &
 * Shoemake 1991). See shared/reference/algorithms.md section 9 and vesselvtk/convolution.py.
 *
 * One segment, axis a -> a + L e, kernel width d = ln 2 / r^2, normalisation c = sqrt(d/pi):
 *   F_e(x) = int_0^L c exp(-d |x - a - s e|^2) ds
 *          = 1/2 exp(-d rho^2) [erf(sqrt(d) (L - t)) + erf(sqrt(d) t)]
 * with t = <x - a, e> and rho the distance to the line. Writing g = exp(-d rho^2),
 * A = g erfc(|u2|) = erfc-part at a (u2 = sqrt(d) t), B = g erfc(|u1|) (u1 = sqrt(d)(L - t)):
 *   0 <= t <= L : F_e = g - (A + B) / 2
 *   t > L       : F_e = (B - A) / 2
 *   t < 0       : F_e = (A - B) / 2
 * (no cancellation of erf(u1) + erf(u2) near 2, and A, B keep their relative accuracy far
 * from the segment). erfc uses the Chebyshev fit of Numerical Recipes (erfcc, fractional
 * error < 1.2e-7 everywhere): erfc(z) = tau exp(-z^2 + P(tau)), tau = 1 / (1 + z/2), so that
 * g * erfc(|u2|) = tau exp(-d |x - a|^2 + P(tau)): two exponentials merge into one.
 * Support: F_e = 0 where the distance from x to the segment exceeds Rc (set by the host from
 * the cut-off), which changes F by less than the cut-off (F_e <= exp(-d D^2)).
 *
 * PoCL (shared/reference/pocl-facts.md): built-ins are out-of-line calls that spill every
 * vector register, so exp is written with operators (VV_EXP16 below: 2^n by exponent bits,
 * degree-6 polynomial for 2^f, relative error ~4e-7 for the arguments seen here), the tests
 * use ternaries, and each work-item computes 16 voxels as one float16.
 *
 * Segment record (float16), grid-local coordinates (voxel (i,j,k) at (i hx, j hy, k hz)):
 *   s0 s1 s2 a;  s3 s4 s5 e (unit);  s6 L;  s7 d;  s8 sqrt(d);  s9 Rc^2;  sa r;
 *   sb the binning threshold;  sc..se unused;  sf edge id (as_int bits).
 * Grid: dims are multiples of 4; cell (cx, cy, cz) holds voxels 4cx..4cx+3 etc. The host
 * lists per active cell the segments whose support reaches the cell; one work-item is one
 * z-slice of one active cell: 4 x 4 voxels (x fastest) as the 16 lanes.
 */

#define VV_EXP16(X, OUT) do {                                                         \
    float16 ex_t = (X) * 1.44269504088896341f;                                        \
    ex_t = ex_t < -125.0f ? -125.0f : ex_t;                                           \
    float16 ex_m = ex_t + 12582912.0f;                                                \
    int16 ex_nb = as_int16(ex_m);                                                     \
    float16 ex_f = ex_t - (ex_m - 12582912.0f);                                       \
    float16 ex_p = 1.535336188319500e-4f;                                             \
    ex_p = ex_p * ex_f + 1.339887440266574e-3f;                                       \
    ex_p = ex_p * ex_f + 9.618437357674640e-3f;                                       \
    ex_p = ex_p * ex_f + 5.550332471162809e-2f;                                       \
    ex_p = ex_p * ex_f + 2.402264791363012e-1f;                                       \
    ex_p = ex_p * ex_f + 6.931472028550421e-1f;                                       \
    ex_p = ex_p * ex_f + 1.0f;                                                        \
    OUT = ex_p * as_float16((ex_nb - (0x4B400000 - 127)) << 23);                      \
} while (0)

/* P(tau) of Numerical Recipes' erfcc, minus z^2 added by the caller */
#define VV_ERFC_P(T, OUT) do {                                                        \
    OUT = 0.17087277f;                                                                \
    OUT = OUT * (T) - 0.82215223f;                                                    \
    OUT = OUT * (T) + 1.48851587f;                                                    \
    OUT = OUT * (T) - 1.13520398f;                                                    \
    OUT = OUT * (T) + 0.27886807f;                                                    \
    OUT = OUT * (T) - 0.18628806f;                                                    \
    OUT = OUT * (T) + 0.09678418f;                                                    \
    OUT = OUT * (T) + 0.37409196f;                                                    \
    OUT = OUT * (T) + 1.00002368f;                                                    \
    OUT = OUT * (T) - 1.26551223f;                                                    \
} while (0)

/* Field contribution of segment S at the 16 points (PX, PY, PZ), added to ACC. */
#define CONV_ADD(S, PX, PY, PZ, ACC) do {                                             \
    float16 cv_wx = (PX) - (S).s0, cv_wy = (PY) - (S).s1, cv_wz = (PZ) - (S).s2;      \
    float16 cv_t = cv_wx * (S).s3 + cv_wy * (S).s4 + cv_wz * (S).s5;                  \
    float16 cv_cx = cv_wy * (S).s5 - cv_wz * (S).s4;                                  \
    float16 cv_cy = cv_wz * (S).s3 - cv_wx * (S).s5;                                  \
    float16 cv_cz = cv_wx * (S).s4 - cv_wy * (S).s3;                                  \
    float16 cv_r2 = cv_cx * cv_cx + cv_cy * cv_cy + cv_cz * cv_cz;                    \
    float16 cv_tb = cv_t - (S).s6;                                                    \
    float16 cv_da = cv_t * cv_t + cv_r2;           /* |x - a|^2 */                    \
    float16 cv_db = cv_tb * cv_tb + cv_r2;         /* |x - b|^2 */                    \
    int16 cv_before = cv_t < 0.0f, cv_after = cv_tb > 0.0f;                           \
    float16 cv_D2 = cv_before ? cv_da : (cv_after ? cv_db : cv_r2);                   \
    float16 cv_z2 = (S).s8 * (cv_before ? -cv_t : cv_t);      /* |u2| */              \
    float16 cv_z1 = (S).s8 * (cv_after ? cv_tb : -cv_tb);     /* |u1| */              \
    float16 cv_ta = 1.0f / (1.0f + 0.5f * cv_z2);                                     \
    float16 cv_tbb = 1.0f / (1.0f + 0.5f * cv_z1);                                    \
    float16 cv_pa, cv_pb, cv_ea, cv_eb, cv_g;                                         \
    VV_ERFC_P(cv_ta, cv_pa);                                                          \
    VV_ERFC_P(cv_tbb, cv_pb);                                                         \
    VV_EXP16(cv_pa - (S).s7 * cv_da, cv_ea);                                          \
    VV_EXP16(cv_pb - (S).s7 * cv_db, cv_eb);                                          \
    VV_EXP16(-(S).s7 * cv_r2, cv_g);                                                  \
    float16 cv_A = cv_ta * cv_ea, cv_B = cv_tbb * cv_eb;                              \
    float16 cv_v = cv_before ? 0.5f * (cv_A - cv_B)                                   \
                             : (cv_after ? 0.5f * (cv_B - cv_A)                       \
                                         : cv_g - 0.5f * (cv_A + cv_B));              \
    ACC += cv_D2 <= (S).s9 ? cv_v : 0.0f;                                             \
} while (0)

/* Binning on the device (vesselvtk.cl.cellgrid.bin_into_cells): a segment is listed in
 * every cell whose centre lies within its threshold (record field sb: R_c + 1.5 |h|, grown
 * by more than the float32 rounding, so the lists hold at least the host reference's
 * (convolution._bin) entries; an extra entry adds exact zeros: the field kernel tests R_c per
 * voxel). bin_count: one work-item a segment over the cells of its box (cell_edt.h), the
 * distance from a cell centre to the segment's axis piece; bin_fill (cell_edt.h) scatters;
 * conv_sort_lists puts each cell's list in segment order (atomic slots come in any order;
 * sorted, the sums and so the field are the same on every run). */
#include "vv_builtins.h"
#include "cell_edt.h"

__kernel void bin_count(__global const float16* segs, const int nseg, BIN_COUNT_ARGS)
{
    const int i = get_global_id(0);
    if (i >= nseg) return;
    const float16 S = segs[i];
#define PIECE_DIST(PX, PY, PZ, D) do {                                                  \
    const float16 wx_ = (PX) - S.s0, wy_ = (PY) - S.s1, wz_ = (PZ) - S.s2;              \
    float16 t_ = wx_ * S.s3 + wy_ * S.s4 + wz_ * S.s5;                                  \
    t_ = t_ < 0.0f ? 0.0f : t_;                                                         \
    t_ = t_ > S.s6 ? S.s6 : t_;                                                         \
    const float16 qx_ = wx_ - t_ * S.s3, qy_ = wy_ - t_ * S.s4, qz_ = wz_ - t_ * S.s5;  \
    D = VV_SQRT16(qx_ * qx_ + qy_ * qy_ + qz_ * qz_); } while (0)
#define AS_IS(X) (X)
    BIN_COUNT_CELLS(PIECE_DIST, S.sb, -1.0f, AS_IS);
#undef PIECE_DIST
#undef AS_IS
}

__kernel void conv_sort_lists(__global const uint* offsets, const int ncells,
                              __global int* lists)
{
    const int c = get_global_id(0);
    if (c >= ncells) return;
    const int a = offsets[c], b = offsets[c + 1];
    for (int i = a + 1; i < b; ++i) {      /* insertion sort: the lists are short */
        const int v = lists[i];
        int j = i - 1;
        while (j >= a && lists[j] > v) { lists[j + 1] = lists[j]; --j; }
        lists[j + 1] = v;
    }
}

/* One work-item: z-slice (gid % 4) of active cell (gid / 4).
 * cells: active cell coordinates (cx, cy, cz, list start); counts: list length. */
__kernel void conv_field(__global const float16* segs,
                         __global const int4* cells, __global const int* counts,
                         __global const int* lists, const int n_active,
                         const int nx, const int ny,
                         const float hx, const float hy, const float hz,
                         __global float* field)
{
    const int gid = get_global_id(0);
    const int ci = gid >> 2;
    if (ci >= n_active) return;
    const int dz = gid & 3;
    const int4 c = cells[ci];
    const int n = counts[ci];
    const float16 lx = (float16)(0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3);
    const float16 ly = (float16)(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3);
    const float16 px = ((float)(4 * c.x) + lx) * hx;
    const float16 py = ((float)(4 * c.y) + ly) * hy;
    const float16 pz = (float16)((float)(4 * c.z + dz) * hz);
    float16 acc = 0.0f;
    __global const int* lst = lists + c.w;
    for (int k = 0; k < n; ++k) {
        const float16 S = segs[lst[k]];
        CONV_ADD(S, px, py, pz, acc);
    }
    /* four aligned float4 rows (nx is a multiple of 4) */
    const long base = (long)(4 * c.x) + (long)nx * ((long)(4 * c.y) + (long)ny * (long)(4 * c.z + dz));
    *((__global float4*)(field + base)) = acc.s0123;
    *((__global float4*)(field + base + nx)) = acc.s4567;
    *((__global float4*)(field + base + 2 * nx)) = acc.s89ab;
    *((__global float4*)(field + base + 3 * nx)) = acc.scdef;
}

/* The same field at arbitrary points (for tests and probes): 16 points per work-item,
 * brute force over all segments (no cut-off lists). */
__kernel void conv_points(__global const float16* segs, const int nseg,
                          __global const float16* px, __global const float16* py,
                          __global const float16* pz, __global float16* out, const int nb)
{
    const int i = get_global_id(0);
    if (i >= nb) return;
    const float16 x = px[i], y = py[i], z = pz[i];
    float16 acc = 0.0f;
    for (int k = 0; k < nseg; ++k) {
        const float16 S = segs[k];
        CONV_ADD(S, x, y, z, acc);
    }
    out[i] = acc;
}

/* The labels of the convolution surface's vertices: the exactly nearest edge of the tree's
 * sphere-cone union (SDF semantics, sphere_cone.h; not the largest contributing kernel).
 * 16 vertices a work-item (grid-local positions pos, 3 floats a vertex). Each vertex first
 * takes as its upper bound B the nearest of the edges whose kernel pieces are listed in its
 * cell (offsets: the binning's list offsets of every grid cell, lists[offsets[c] ..
 * offsets[c + 1]]; piece_edge: a piece's edge id), then the cluster pruning over all edges
 * (clusters.h: segs, spheres, clusters are the tree's exact records in Morton order, index
 * maps an edge id to its record) visits every edge that can come within B: the result is the nearest edge up
 * to float32 rounding, the lowest id among equal distances; radius: that edge's radius at
 * the vertex's projection on its axis (linear between the end radii, clamped to the edge). */
#include "clusters.h"

__kernel void conv_label(__global const float* pos, const int nv,
                         __global const float16* segs, __global const float4* spheres,
                         __global const float4* clusters, const int nclusters, const int nseg,
                         __global const int* index, __global const uint* offsets,
                         __global const int* lists, __global const int* piece_edge,
                         const int ncx, const int ncy, const int ncz, const float ix,
                         const float iy, const float iz, __global int* label,
                         __global float* radius)
{
    const int i0 = 16 * (int)get_global_id(0);
    if (i0 >= nv) return;
    float px[16] __attribute__((aligned(64))), py[16] __attribute__((aligned(64)));
    float pz[16] __attribute__((aligned(64))), b[16] __attribute__((aligned(64)));
    int bs[16] __attribute__((aligned(64))), bj[16] __attribute__((aligned(64)));
    for (int l = 0; l < 16; ++l) {
        const int i = i0 + l < nv ? i0 + l : nv - 1;   /* (lanes past the end repeat the last) */
        const float x = pos[3 * i], y = pos[3 * i + 1], z = pos[3 * i + 2];
        px[l] = x; py[l] = y; pz[l] = z;
        const int cx = clamp((int)(x * ix), 0, ncx - 1), cy = clamp((int)(y * iy), 0, ncy - 1);
        const int cz = clamp((int)(z * iz), 0, ncz - 1);
        const int c = cx + ncx * (cy + ncy * cz);
        float best = VV_BIG;
        int bid = 0x7fffffff, brec = 0;
        for (uint k = offsets[c]; k < offsets[c + 1]; ++k) {
            const int e = piece_edge[lists[k]], r = index[e];
            const float16 S = segs[r];
            float d;
            SC_DIST(float, int, VV_SQRT1, S, x, y, z, d);
            if (d < best || (d == best && e < bid)) { best = d; bid = e; brec = r; }
        }
        b[l] = best; bs[l] = bid; bj[l] = brec;
    }
    /* (private arrays as vectors: vload16 / vstore16 are calls on PoCL) */
    const float16 PX = *(float16*)px, PY = *(float16*)py, PZ = *(float16*)pz;
    float16 B = *(float16*)b;
    int16 BS = *(int16*)bs, BJ = *(int16*)bj;
    float16 R = B;
    VISIT_NEAR(PX, PY, PZ, R, j, S, d, {
        const int16 id = (int16)(as_int(S.sf));
        const int16 m = (d < B) | ((d == B) & (id < BS));
        B = m ? d : B;
        BS = m ? id : BS;
        BJ = m ? (int16)(j) : BJ;
        R = B;
    });
    *(int16*)bs = BS;
    *(int16*)bj = BJ;
    const int n = nv - i0 < 16 ? nv - i0 : 16;
    for (int l = 0; l < n; ++l) {
        /* the edge's radius at the vertex's projection on its axis, clamped to the edge */
        const float16 S = segs[bj[l]];
        const float t = (px[l] - S.s0) * S.s3 + (py[l] - S.s1) * S.s4 + (pz[l] - S.s2) * S.s5;
        const float u = S.s6 > 0.0f ? clamp(t / S.s6, 0.0f, 1.0f) : 0.0f;
        label[i0 + l] = bs[l];
        radius[i0 + l] = S.s7 + u * (S.s8 - S.s7);
    }
}
