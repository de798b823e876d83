/* sdf.cl -- SDF volume of a vessel tree from its skeleton (Lichtenberg et al., VCBM 2019,
 * section 3.2, after Krayer & Mueller 2019): bin segments into a coarse cell grid, an exact
 * separable Euclidean distance transform over the occupied cells, exact refine per voxel.
 *
 * Grid: voxel (i, j, k) sits at local position (i hx, j hy, k hz) (world = origin + local);
 * point data in VTK order, index i + nx (j + ny k). Cells are 4^3 voxels: cell (cx, cy, cz)
 * holds voxels 4cx..4cx+3 etc.; its centre is at ((4cx + 1.5) hx, ...), its box
 * [4cx - 0.5, 4cx + 3.5] hx (boxes tile space).
 *
 * Thresholds (set by the host):
 *   T  = RV + B: a segment is listed in a cell when d_e(centre) <= T, with RV = the largest
 *        voxel-to-centre distance (1.5 |h|) and B the band (2 voxel diagonals). Since d_e is
 *        1-Lipschitz, a voxel v of the cell with d(v) < T - |v - c| (>= B) finds its nearest
 *        segment in that one list, and for every voxel d(v) >= min(U, T - |v - c|) where U is
 *        the minimum over the list.
 *   RB = the box half diagonal (2 |h|): a cell is "core" when some d_e(centre) <= RB, so every
 *        surface point lies in a core box and d(v) >= D - RB - |v - c| with D the distance
 *        from c to the nearest core cell centre (the EDT below).
 * Per cell G = max(T, min(D - RB, Bd)) (Bd: distance to the border of the cell region, only
 * when the surface leaves the grid); the refine stores min(U, G - |v - c|): exact where
 * that is U (the whole band and everything inside the vessels), a lower bound elsewhere.
 */
#include "sphere_cone.h"
#include "cell_edt.h"

/* Binning, pass 1: one work-item per segment visits the cells of its box (computed by the
 * host: the cells whose centre lies within T of the segment's bounding box), 16 cells at a
 * time (a 4 x 4 block in x, y as float16 lanes). Each hit (d_e(centre) <= T) takes a slot in
 * its cell with an atomic increment and is recorded as (cell, slot, d) in the segment's
 * part of the hit arrays (capacity: the box size), so the fill needs no second evaluation.
 * A hit with d <= RB marks the cell as core. */
__kernel void bin_count(__global const float16* segs, const int nseg, BIN_COUNT_ARGS)
{
    const int i = get_global_id(0);
    if (i >= nseg) return;
    const float16 S = segs[i];
#define SEG_DIST(PX, PY, PZ, D) SC_DIST(float16, int16, VV_SQRT16, S, PX, PY, PZ, D)
#define AS_IS(X) (X)
    BIN_COUNT_CELLS(SEG_DIST, T, RB, AS_IS);
#undef SEG_DIST
#undef AS_IS
}

/* Binning, pass 2: bin_fill of cell_edt.h. */

/* EDT pass 1, one work-item per (cy, cz) row: for each cell of the row the segment
 * nearest to its centre (the far-field segment of the empty cells that have this one as
 * nearest core cell; ties: the lower segment index), then the nearest core cell along x.
 * g = squared distance (world units), idx = that cell (or -1). */
__kernel void edt_x(__global const uchar* core, __global const uint* offsets,
                    __global const int* lists, __global const float* listd,
                    const int ncx, const int ncy, const int ncz,
                    const float wx, __global float* g, __global int* idx,
                    __global const float16* segs, __global int* cellseg)
{
    EDT_X_ROW(wx, cellseg[row + cx] = bi >= 0 ? as_int(segs[bi].sf) : -1;, )
}

/* FH_PASS: cell_edt.h */

__kernel void edt_y(__global float* g, __global int* idx,
                    const int ncx, const int ncy, const int ncz, const float wy)
{
    const int cx = get_global_id(0), cz = get_global_id(1);
    if (cx >= ncx || cz >= ncz) return;
    const int base = CELL_IDX(cx, 0, cz);
    const float w2 = wy * wy;
    FH_PASS(ncy, ncx, base, w2)
    FH_WRITE(ncy, ncx, base, w2)
}

/* EDT pass 3 along z, then per cell: G (lower-bound offset) and, for an empty cell, the
 * far-field segment: that of its nearest core cell (nearest to that cell's centre). */
__kernel void edt_z(__global const float* g, __global const int* idx,
                    const int ncx, const int ncy, const int ncz, const float wz,
                    __global const uint* offsets,
                    const float hx, const float hy, const float hz,
                    const float T, const float RB, const int outside,
                    __global float* cellG, __global int* cellseg)
{
    const int cx = get_global_id(0), cy = get_global_id(1);
    if (cx >= ncx || cy >= ncy) return;
    const int base = CELL_IDX(cx, cy, 0);
    const int stride = ncx * ncy;
    const float w2 = wz * wz;
    FH_PASS(ncz, stride, base, w2)
    EDT_Z_CELLS(
        if (offsets[c] == offsets[c + 1])
            cellseg[c] = near >= 0 ? cellseg[CELL_IDX(nx_, ny_, nz_)] : -1;)
}

/* Refine: one work-item = 16 x 4 voxels (x, y) at one z: 4 cells side by side. Each cell's
 * list is evaluated on its 4 x 4 tile (the 16 lanes of a float16, one list for all lanes),
 * then the four tiles are transposed into four rows of 16 voxels for full, aligned
 * 64-byte stores (pocl-facts: 2-3x cheaper than 16-byte pieces). */
#define REFINE_TILE(Q, BEST, BS)                                                      \
    float16 BEST = (float16)(VV_BIG);                                                \
    int16 BS;                                                                        \
    {                                                                                \
        const int cx = cx0 + (Q);                                                    \
        const int c = crow + (cx < ncx ? cx : ncx - 1);                              \
        const uint ka = offsets[c], kb = cx < ncx ? offsets[c + 1] : ka;             \
        BS = (int16)(cellseg[c]);                                                    \
        const float16 px = (LXT + (float)(x0 + 4 * (Q))) * hx;                      \
        for (uint k = ka; k < kb; ++k) {                                             \
            const float16 S = segs[lists[k]];                                        \
            float16 d;                                                               \
            SC_DIST(float16, int16, VV_SQRT16, S, px, py, pz, d);                    \
            const int sid = as_int(S.sf);                                            \
            const int16 m = (d < BEST) | ((d == BEST) & ((int16)(sid) < BS));       \
            BEST = m ? d : BEST;                                                     \
            BS = m ? (int16)(sid) : BS;                                              \
        }                                                                            \
        const float16 bound = cellG[c] - r;                                          \
        BEST = BEST < bound ? BEST : bound;                                          \
    }

#ifdef VV_POCL
typedef float vv_float16u __attribute__((ext_vector_type(16), aligned(4)));
typedef int vv_int16u __attribute__((ext_vector_type(16), aligned(4)));
#define STORE16U(P, V, T) (*(__global T*)(P) = (V))
#else
#define STORE16U(P, V, T) vstore16((V), 0, (P))
#endif

#define STORE_ROW(RY, VS, VI)                                                         \
    if (y0 + (RY) < ny && y0 + (RY) >= ey0 && y0 + (RY) < ey0 + eny) {               \
        if (whole) {                                                                 \
            const int base = x0 + nx * (y0 + (RY) + ny * z);                         \
            if (full && aligned) {                                                   \
                *(__global float16*)(sdf + base) = (VS);                             \
                *(__global int16*)(segout + base) = (VI);                            \
            } else if (full) {                                                       \
                STORE16U(sdf + base, (VS), vv_float16u);                             \
                STORE16U(segout + base, (VI), vv_int16u);                            \
            } else {                                                                 \
                float tb[16]; int ts[16];                                            \
                *(float16*)tb = (VS); *(int16*)ts = (VI);                            \
                for (int l = 0; l < nx - x0; ++l) { sdf[base + l] = tb[l];           \
                                                    segout[base + l] = ts[l]; }      \
            }                                                                        \
        } else {  /* a sub-extent: the voxels of [ex0, ex0 + enx) of this row */     \
            const int base = enx * (y0 + (RY) - ey0 + eny * (z - ez0)) - ex0;        \
            float tb[16]; int ts[16];                                                \
            *(float16*)tb = (VS); *(int16*)ts = (VI);                                \
            const int la = ex0 > x0 ? ex0 - x0 : 0;                                  \
            const int lb = ex0 + enx - x0 < 16 ? ex0 + enx - x0 : 16;                \
            for (int l = la; l < lb; ++l) { sdf[base + x0 + l] = tb[l];              \
                                            segout[base + x0 + l] = ts[l]; }         \
        }                                                                            \
    }

__kernel void refine(__global const float16* segs, __global const uint* offsets,
                     __global const int* lists, __global const float* cellG,
                     __global const int* cellseg,
                     const int nx, const int ny, const int nz, const int ncx, const int ncy,
                     const float hx, const float hy, const float hz,
                     __global float* sdf, __global int* segout,
                     const int ox, const int oy, const int oz,
                     const int ex0, const int ey0, const int ez0,
                     const int enx, const int eny, const int enz)
{
    /* tiles from (ox, oy, oz) (ox a multiple of 16, oy of 4); the output holds the voxels
     * [ex0, ex0 + enx) x [ey0, ey0 + eny) x [ez0, ez0 + enz) of the whole grid (all of it
     * when whole), each computed exactly as in the whole grid's build */
    const int x0 = ox + (int)get_global_id(0) * 16, y0 = oy + (int)get_global_id(1) * 4;
    const int z = oz + (int)get_global_id(2);
    if (x0 >= nx || y0 >= ny || z >= nz || z >= ez0 + enz) return;
    const int whole = enx == nx && eny == ny && enz == nz;
    const int cx0 = x0 >> 2;
    const int crow = ncx * ((y0 >> 2) + ncy * (z >> 2));
    const float16 LXT = (float16)(0.f, 1.f, 2.f, 3.f, 0.f, 1.f, 2.f, 3.f,
                                  0.f, 1.f, 2.f, 3.f, 0.f, 1.f, 2.f, 3.f);
    const float16 LYT = (float16)(0.f, 0.f, 0.f, 0.f, 1.f, 1.f, 1.f, 1.f,
                                  2.f, 2.f, 2.f, 2.f, 3.f, 3.f, 3.f, 3.f);
    const float16 py = (LYT + (float)y0) * hy;
    const float pz = (float)z * hz;
    const float16 dx = (LXT - 1.5f) * hx, dy = (LYT - 1.5f) * hy;
    const float dz = ((float)(z & 3) - 1.5f) * hz;
    const float16 r = VV_SQRT16(dx * dx + dy * dy + dz * dz);
    REFINE_TILE(0, b0, s0)
    REFINE_TILE(1, b1, s1)
    REFINE_TILE(2, b2, s2)
    REFINE_TILE(3, b3, s3)
    const int full = x0 + 16 <= nx, aligned = (nx & 15) == 0;
    STORE_ROW(0, ((float16)(b0.s0123, b1.s0123, b2.s0123, b3.s0123)),
                 ((int16)(s0.s0123, s1.s0123, s2.s0123, s3.s0123)))
    STORE_ROW(1, ((float16)(b0.s4567, b1.s4567, b2.s4567, b3.s4567)),
                 ((int16)(s0.s4567, s1.s4567, s2.s4567, s3.s4567)))
    STORE_ROW(2, ((float16)(b0.s89ab, b1.s89ab, b2.s89ab, b3.s89ab)),
                 ((int16)(s0.s89ab, s1.s89ab, s2.s89ab, s3.s89ab)))
    STORE_ROW(3, ((float16)(b0.scdef, b1.scdef, b2.scdef, b3.scdef)),
                 ((int16)(s0.scdef, s1.scdef, s2.scdef, s3.scdef)))
}

/* Exact queries at arbitrary local points through the cell lists: the nearest cell centre's
 * list; certified[i] = 1 when the result is provably exact (d <= T - |p - c|). */
__kernel void query(__global const float* pts, const int npts,
                    __global const float16* segs, __global const uint* offsets,
                    __global const int* lists, const int ncx, const int ncy, const int ncz,
                    const float hx, const float hy, const float hz, const float T,
                    __global float* dist, __global int* segout, __global int* certified)
{
    const int i = get_global_id(0);
    if (i >= npts) return;
    const float px = pts[3 * i], py = pts[3 * i + 1], pz = pts[3 * i + 2];
    float f;
    f = (px / hx - 1.5f) * 0.25f + 0.5f; int cx = (int)f; cx = (float)cx > f ? cx - 1 : cx;
    f = (py / hy - 1.5f) * 0.25f + 0.5f; int cy = (int)f; cy = (float)cy > f ? cy - 1 : cy;
    f = (pz / hz - 1.5f) * 0.25f + 0.5f; int cz = (int)f; cz = (float)cz > f ? cz - 1 : cz;
    cx = cx < 0 ? 0 : (cx >= ncx ? ncx - 1 : cx);
    cy = cy < 0 ? 0 : (cy >= ncy ? ncy - 1 : cy);
    cz = cz < 0 ? 0 : (cz >= ncz ? ncz - 1 : cz);
    const int c = CELL_IDX(cx, cy, cz);
    const float dx = px - (4.0f * cx + 1.5f) * hx, dy = py - (4.0f * cy + 1.5f) * hy;
    const float dz = pz - (4.0f * cz + 1.5f) * hz;
    const float bound = T - VV_SQRT1(dx * dx + dy * dy + dz * dz);
    float best = VV_BIG; int bs = -1;
    for (uint k = offsets[c]; k < offsets[c + 1]; ++k) {
        const float16 S = segs[lists[k]];
        float d;
        SC_DIST(float, int, VV_SQRT1, S, px, py, pz, d);
        if (d < best) { best = d; bs = as_int(S.sf); }
    }
    dist[i] = best;
    segout[i] = bs;
    certified[i] = best <= bound ? 1 : 0;
}

/* Exclusive prefix sum on one work-item: the fallback when pyopencl.scan (it needs mako)
 * is not available. */
/* Brute force over all segments for 16 query points per work-item (float16 lanes; points
 * as three padded coordinate arrays): the fallback of `query` where the lists cannot
 * certify the answer. */
__kernel void query_brute(__global const float16* xs, __global const float16* ys,
                          __global const float16* zs, const int nblocks,
                          __global const float16* segs, const int nseg,
                          __global float16* dist, __global int16* segout)
{
    const int i = get_global_id(0);
    if (i >= nblocks) return;
    const float16 px = xs[i], py = ys[i], pz = zs[i];
    float16 best = (float16)(VV_BIG);
    int16 bs = (int16)(-1);
    for (int k = 0; k < nseg; ++k) {
        const float16 S = segs[k];
        float16 d;
        SC_DIST(float16, int16, VV_SQRT16, S, px, py, pz, d);
        const int16 m = d < best;
        best = m ? d : best;
        bs = m ? (int16)(as_int(S.sf)) : bs;
    }
    dist[i] = best;
    segout[i] = bs;
}
