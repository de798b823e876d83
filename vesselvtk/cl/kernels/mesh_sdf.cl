/* mesh_sdf.cl -- signed distance volume of a closed triangle mesh (the organ, a tumour),
 * the same design as the vessel SDF (sdf.cl; Krayer & Mueller 2019): triangles binned into
 * cells of 4^3 voxels by their band, an exact point-triangle distance in the band, a
 * conservative far field from an exact EDT over the cell grid, the sign from the
 * angle-weighted pseudonormals of Baerentzen & Aanaes (IEEE TVCG 2005).
 *
 * Grid and cells as in sdf.cl: voxel (i, j, k) at local (i hx, j hy, k hz), VTK order; cell
 * (cx, cy, cz) holds voxels 4cx..4cx+3 (and y, z alike), centre ((4cx + 1.5) hx, ...).
 *
 * Thresholds (host):
 *   T  = max(1.5 |h| + B, 4.01 max(h)): a cell lists a triangle with d_t(centre) <= T
 *        (|h| the voxel diagonal, B = 2 |h| the band). d is 1-Lipschitz, so a voxel v of the
 *        cell with |d(v)| < T - |v - c| finds its nearest triangle in that list (exact there,
 *        which contains the band); elsewhere |d(v)| >= T - |v - c|. T >= 4 h also makes the
 *        centre of every face-neighbour cell lie inside the surface-free ball of an empty
 *        cell's centre, which the sign propagation below relies on.
 *   RB = 2 |h| (the cell box half diagonal): a cell is "core" when some d_t(centre) <= RB.
 * Per cell G = max(T, min(D - RB, Bd)) as in sdf.cl; the value's magnitude is
 * min(U, G - |v - c|), U the list minimum: exact where U is the smaller, a lower bound
 * elsewhere (sphere tracing stays safe).
 *
 * Sign. The centre of a listed cell takes the pseudonormal sign of its nearest listed
 * triangle (the global nearest: the list holds every triangle within T). An empty cell has
 * no surface within T > 4 h of its centre, so it shares the sign of each face neighbour's
 * centre: the EDT's three row passes carry the known signs along x, then y, then z (a cell
 * still unknown after x lies in a row of empty cells, and so on); if no cell is listed at
 * all the host's sign (winding number at one point) is used. A voxel takes its cell
 * centre's sign when U > |v - c| + margin (the ball of radius |d(v)| around v then holds
 * c and no surface), else the pseudonormal sign of its own nearest triangle.
 *
 * Triangle record: two float16 (128 bytes), local coordinates, CCW seen from outside:
 *   R0: s0-2 a, s3-5 ba = b - a, s6-8 ac = a - c, s9-b n (unit face normal),
 *       sc-se q_ab = ba x n (outward normal of the edge plane of ab), sf id (int bits)
 *   R1: s0-2 cb = c - b, s3-5 q_bc = cb x n, s6-8 q_ca = ac x n,
 *       s9 1/|ba|^2, sa 1/|cb|^2, sb 1/|ac|^2, sc-sf 0
 * A degenerate (zero-area) triangle is not listed at all (host).
 * Pseudonormals: 24 floats a triangle: face n, edge ab, bc, ca (sums of the two face
 * normals), vertex a, b, c (angle-weighted sums), 3 unused.
 */
#include "vv_builtins.h"

#include "cell_edt.h"

/* Squared distance from (PX, PY, PZ) to a triangle (Ericson, Real-Time Collision Detection
 * 5.1.5, arranged for lanes): inside the prism over the triangle the squared distance to
 * its plane, else the least squared distance to its three edges. FT/IT: float, int or
 * float16, int16. */
#define TRI_D2(FT, IT, R0, R1, PX, PY, PZ, OUT) do {                                 \
    const FT t_ax = (PX) - (R0).s0, t_ay = (PY) - (R0).s1, t_az = (PZ) - (R0).s2;   \
    const FT t_bx = t_ax - (R0).s3, t_by = t_ay - (R0).s4, t_bz = t_az - (R0).s5;   \
    const FT t_cx = t_ax + (R0).s6, t_cy = t_ay + (R0).s7, t_cz = t_az + (R0).s8;   \
    const IT t_out = ((R0).sc * t_ax + (R0).sd * t_ay + (R0).se * t_az > 0.0f)      \
                   | ((R1).s3 * t_bx + (R1).s4 * t_by + (R1).s5 * t_bz > 0.0f)      \
                   | ((R1).s6 * t_cx + (R1).s7 * t_cy + (R1).s8 * t_cz > 0.0f);     \
    FT t_t = ((R0).s3 * t_ax + (R0).s4 * t_ay + (R0).s5 * t_az) * (R1).s9;          \
    t_t = t_t < 0.0f ? (FT)(0.0f) : (t_t > 1.0f ? (FT)(1.0f) : t_t);                \
    FT t_ux = (R0).s3 * t_t - t_ax, t_uy = (R0).s4 * t_t - t_ay;                    \
    FT t_uz = (R0).s5 * t_t - t_az;                                                 \
    FT t_e = t_ux * t_ux + t_uy * t_uy + t_uz * t_uz;                               \
    t_t = ((R1).s0 * t_bx + (R1).s1 * t_by + (R1).s2 * t_bz) * (R1).sa;             \
    t_t = t_t < 0.0f ? (FT)(0.0f) : (t_t > 1.0f ? (FT)(1.0f) : t_t);                \
    t_ux = (R1).s0 * t_t - t_bx; t_uy = (R1).s1 * t_t - t_by;                       \
    t_uz = (R1).s2 * t_t - t_bz;                                                    \
    FT t_f = t_ux * t_ux + t_uy * t_uy + t_uz * t_uz;                               \
    t_e = t_f < t_e ? t_f : t_e;                                                    \
    t_t = ((R0).s6 * t_cx + (R0).s7 * t_cy + (R0).s8 * t_cz) * (R1).sb;             \
    t_t = t_t < 0.0f ? (FT)(0.0f) : (t_t > 1.0f ? (FT)(1.0f) : t_t);                \
    t_ux = (R0).s6 * t_t - t_cx; t_uy = (R0).s7 * t_t - t_cy;                       \
    t_uz = (R0).s8 * t_t - t_cz;                                                    \
    t_f = t_ux * t_ux + t_uy * t_uy + t_uz * t_uz;                                  \
    t_e = t_f < t_e ? t_f : t_e;                                                    \
    const FT t_n = (R0).s9 * t_ax + (R0).sa * t_ay + (R0).sb * t_az;                \
    OUT = t_out ? t_e : t_n * t_n;                                                  \
} while (0)

/* Sign of the distance at local point p (scalars) from triangle k, its nearest: the dot
 * of p - q (q the closest point) with the pseudonormal of the feature q lies on (face,
 * edge or vertex). Only evaluated at cell centres and at voxels within |v - c| of the
 * surface, so a plain function is fine here. Returns +1 (outside) or -1. */
float tri_sign(__global const float16* tri, __global const float* pn, const int k,
               const float px, const float py, const float pz)
{
    const float16 R0 = tri[2 * k], R1 = tri[2 * k + 1];
    __global const float* N = pn + 24 * k;
    const float ax = px - R0.s0, ay = py - R0.s1, az = pz - R0.s2;
    const float bx = ax - R0.s3, by = ay - R0.s4, bz = az - R0.s5;
    const float cx = ax + R0.s6, cy = ay + R0.s7, cz = az + R0.s8;
    const int out = (R0.sc * ax + R0.sd * ay + R0.se * az > 0.0f)
                  | (R1.s3 * bx + R1.s4 * by + R1.s5 * bz > 0.0f)
                  | (R1.s6 * cx + R1.s7 * cy + R1.s8 * cz > 0.0f);
    float s;
    if (!out) {
        s = R0.s9 * ax + R0.sa * ay + R0.sb * az;
    } else {
        /* the nearest edge; its parameter decides edge or end vertex */
        float best = VV_BIG, wx = 0.0f, wy = 0.0f, wz = 0.0f;
        int feat = 0;
        float t, ux, uy, uz, e;
        /* edge from vertex P (p = q - P) along E (inverse squared length IL): features
         * EDGE, or the vertices V0 (t = 0) / V1 (t = 1) */
#define TRI_EDGE(px, py, pz, ex, ey, ez, IL, V0, V1, EDGE) {                              \
        t = ((ex) * (px) + (ey) * (py) + (ez) * (pz)) * (IL);                             \
        t = t < 0.0f ? 0.0f : (t > 1.0f ? 1.0f : t);                                      \
        ux = (px) - (ex) * t; uy = (py) - (ey) * t; uz = (pz) - (ez) * t;                 \
        e = ux * ux + uy * uy + uz * uz;                                                  \
        if (e < best) { best = e; wx = ux; wy = uy; wz = uz;                              \
                        feat = t <= 0.0f ? (V0) : (t >= 1.0f ? (V1) : (EDGE)); } }
        TRI_EDGE(ax, ay, az, R0.s3, R0.s4, R0.s5, R1.s9, 4, 5, 1)
        TRI_EDGE(bx, by, bz, R1.s0, R1.s1, R1.s2, R1.sa, 5, 6, 2)
        TRI_EDGE(cx, cy, cz, R0.s6, R0.s7, R0.s8, R1.sb, 6, 4, 3)
#undef TRI_EDGE
        s = wx * N[3 * feat] + wy * N[3 * feat + 1] + wz * N[3 * feat + 2];
    }
    return s >= 0.0f ? 1.0f : -1.0f;
}

/* Binning, pass 1 (as sdf.cl bin_count): one work-item per triangle visits the cells
 * whose centres lie within T of its bounding box, 16 at a time (a 4 x 4 block of cells in
 * x, y as float16 lanes); a hit (d <= T) takes a slot in its cell by an atomic increment
 * and is recorded as (cell, slot, d); d <= RB marks the cell core. */
__kernel void bin_count(__global const float16* tri, const int ntri, BIN_COUNT_ARGS)
{
    const int i = get_global_id(0);
    if (i >= ntri) return;
    const float16 R0 = tri[2 * i], R1 = tri[2 * i + 1];
    const float T2 = T * T, RB2 = RB * RB;
#define TRI_SQ(PX, PY, PZ, D) TRI_D2(float16, int16, R0, R1, PX, PY, PZ, D)
    BIN_COUNT_CELLS(TRI_SQ, T2, RB2, VV_SQRT1);   /* squared distances; lists keep d */
#undef TRI_SQ
}

/* Binning, pass 2: bin_fill of cell_edt.h. */

/* carry the known signs (+-1) of a line of cells into its unknown (0) ones */
#define SIGN_FILL(N, STRIDE, BASE) {                                                   \
    char last = 0;                                                                     \
    for (int q = 0; q < (N); ++q) {                                                    \
        const char s = sgn[(BASE) + q * (STRIDE)];                                     \
        if (s) last = s; else if (last) sgn[(BASE) + q * (STRIDE)] = last;            \
    }                                                                                  \
    last = 0;                                                                          \
    for (int q = (N) - 1; q >= 0; --q) {                                               \
        const char s = sgn[(BASE) + q * (STRIDE)];                                     \
        if (s) last = s; else if (last) sgn[(BASE) + q * (STRIDE)] = last;            \
    }                                                                                  \
}

/* EDT pass 1 per (cy, cz) row: the sign of every listed cell's centre, carried along the
 * row; the nearest core cell along x (g = squared distance, idx = that cell or -1). */
__kernel void edt_x(__global const uchar* core, __global const uint* offsets,
                    __global const int* lists, __global const float* listd,
                    __global const float16* tri, __global const float* pn,
                    const int ncx, const int ncy, const int ncz,
                    const float hx, const float hy, const float hz,
                    __global float* g, __global int* idx, __global char* sgn)
{
    EDT_X_ROW(4.0f * hx,
              sgn[row + cx] = bi < 0 ? 0 : (tri_sign(tri, pn, bi, (4.0f * cx + 1.5f) * hx,
                                                     (4.0f * cy + 1.5f) * hy,
                                                     (4.0f * cz + 1.5f) * hz) > 0.0f ? 1 : -1);,
              SIGN_FILL(ncx, 1, row))
}

/* FH_PASS: cell_edt.h */

__kernel void edt_y(__global float* g, __global int* idx, __global char* sgn,
                    const int ncx, const int ncy, const int ncz, const float wy)
{
    const int cx = get_global_id(0), cz = get_global_id(1);
    if (cx >= ncx || cz >= ncz) return;
    const int base = CELL_IDX(cx, 0, cz);
    SIGN_FILL(ncy, ncx, base)
    const float w2 = wy * wy;
    FH_PASS(ncy, ncx, base, w2)
    FH_WRITE(ncy, ncx, base, w2)
}

/* EDT pass 3 along z, the last sign fill (cells still unknown take `sign0`), and per
 * cell G = max(T, min(D - RB, Bd)). */
__kernel void edt_z(__global const float* g, __global const int* idx, __global char* sgn,
                    const int ncx, const int ncy, const int ncz, const float wz,
                    const float hx, const float hy, const float hz,
                    const float T, const float RB, const int outside, const int sign0,
                    __global float* cellG)
{
    const int cx = get_global_id(0), cy = get_global_id(1);
    if (cx >= ncx || cy >= ncy) return;
    const int base = CELL_IDX(cx, cy, 0);
    const int stride = ncx * ncy;
    SIGN_FILL(ncz, stride, base)
    const float w2 = wz * wz;
    FH_PASS(ncz, stride, base, w2)
    EDT_Z_CELLS(if (!sgn[c]) sgn[c] = (char)sign0;)
}

/* Refine: one work-item = one cell's 4 x 4 voxel tile (x, y) at one z, the 16 lanes of a
 * float16 sharing the cell's list. */
__kernel void refine(__global const float16* tri, __global const float* pn,
                     __global const uint* offsets, __global const int* lists,
                     __global const float* cellG, __global const char* sgn,
                     const int nx, const int ny, const int nz, const int ncx, const int ncy,
                     const float hx, const float hy, const float hz, const float margin,
                     __global float* sdf)
{
    const int cx = get_global_id(0), cy = get_global_id(1), z = get_global_id(2);
    if (cx >= ncx || cy >= ncy || z >= nz) return;
    const int x0 = 4 * cx, y0 = 4 * cy;
    const int c = CELL_IDX(cx, cy, z >> 2);
    const float16 LXT = (float16)(0.f, 1.f, 2.f, 3.f, 0.f, 1.f, 2.f, 3.f,
                                  0.f, 1.f, 2.f, 3.f, 0.f, 1.f, 2.f, 3.f);
    const float16 LYT = (float16)(0.f, 0.f, 0.f, 0.f, 1.f, 1.f, 1.f, 1.f,
                                  2.f, 2.f, 2.f, 2.f, 3.f, 3.f, 3.f, 3.f);
    const float16 px = (LXT + (float)x0) * hx, py = (LYT + (float)y0) * hy;
    const float pz = (float)z * hz;
    const float16 dx = (LXT - 1.5f) * hx, dy = (LYT - 1.5f) * hy;
    const float dz = ((float)(z & 3) - 1.5f) * hz;
    const float16 r = VV_SQRT16(dx * dx + dy * dy + dz * dz);
    const float16 bound = cellG[c] - r;
    const float sc = (float)sgn[c];
    float16 val;
    const uint ka = offsets[c], kb = offsets[c + 1];
    if (ka == kb) {
        val = sc * bound;
    } else {
        float16 best = (float16)(VV_BIG);
        int16 bi = (int16)(0);
        for (uint k = ka; k < kb; ++k) {
            const int t = lists[k];
            const float16 R0 = tri[2 * t], R1 = tri[2 * t + 1];
            float16 d2;
            TRI_D2(float16, int16, R0, R1, px, py, pz, d2);
            const int16 m = d2 < best;
            best = m ? d2 : best;
            bi = m ? (int16)(t) : bi;
        }
        const float16 U = VV_SQRT16(best);
        const float16 mag = U < bound ? U : bound;
        const int16 near = U <= r + margin;
        float tv[16], tx[16], ty[16]; int tn[16], tb[16];
        *(float16*)tv = mag; *(int16*)tn = near; *(int16*)tb = bi;
        *(float16*)tx = px; *(float16*)ty = py;
        for (int l = 0; l < 16; ++l)
            tv[l] *= tn[l] ? tri_sign(tri, pn, tb[l], tx[l], ty[l], pz) : sc;
        val = *(float16*)tv;
    }
    float tv[16];
    *(float16*)tv = val;
    for (int ry = 0; ry < 4; ++ry) {
        if (y0 + ry >= ny) break;
        const int base = x0 + nx * (y0 + ry + ny * z);
        for (int l = 0; l < 4 && x0 + l < nx; ++l) sdf[base + l] = tv[4 * ry + l];
    }
}
