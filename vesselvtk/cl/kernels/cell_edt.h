/* cell_edt.h -- what the cell grids of sdf.cl (segments) and mesh_sdf.cl (triangles) share:
 * cells of 4^3 voxels indexed cx + ncx (cy + ncy cz) (the kernel's ncx, ncy in scope), a
 * cell packed in one int, the binning of items into cell lists (count, fill), the nearest
 * listed item of a cell's list, the nearest core cell along a row, and the 1D lower envelope
 * of parabolas (Felzenszwalb & Huttenlocher 2012) of the distance transform's y and z passes. */
#ifndef VV_CELL_EDT_H
#define VV_CELL_EDT_H

#ifndef MAXN
#define MAXN 64
#endif
#ifndef VV_BIG
#define VV_BIG 3.0e38f
#endif

#define CELL_IDX(cx, cy, cz) ((cx) + ncx * ((cy) + ncy * (cz)))
/* a cell's coordinates packed in one int (at most 1024 cells per axis) */
#define VV_PACK(cx, cy, cz) ((cx) | ((cy) << 10) | ((cz) << 20))

/* Binning, pass 1, the body of a work-item for item i: the cells of its box (boxes[6 i ..],
 * computed by the host) 16 at a time (4 x 4 in x, y as float16 lanes). EVAL(PX, PY, PZ, D)
 * sets the float16 D at the cell centres; a cell is hit where D <= TLIM (it takes a slot of
 * the item's part of the hit arrays, from hitoff[i], with list distance HITD(one lane of D)),
 * and core where D <= RBLIM. */
#define BIN_COUNT_CELLS(EVAL, TLIM, RBLIM, HITD) do {                                 \
    const int x0 = boxes[6 * i], y0 = boxes[6 * i + 1], z0 = boxes[6 * i + 2];        \
    const int x1 = boxes[6 * i + 3], y1 = boxes[6 * i + 4], z1 = boxes[6 * i + 5];    \
    const int16 LXI = (int16)(0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3);        \
    const int16 LYI = (int16)(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3);        \
    uint pos = hitoff[i];                                                             \
    const uint pos0 = pos;                                                            \
    for (int cz = z0; cz <= z1; ++cz) {                                               \
        const float pz = (4.0f * cz + 1.5f) * hz;                                     \
        for (int by = y0; by <= y1; by += 4) {                                        \
            const int16 cy = LYI + by;                                                \
            const float16 py = (4.0f * VV_CVT_F16(cy) + 1.5f) * hy;                   \
            for (int bx = x0; bx <= x1; bx += 4) {                                    \
                const int16 cx = LXI + bx;                                            \
                const float16 px = (4.0f * VV_CVT_F16(cx) + 1.5f) * hx;               \
                float16 d;                                                            \
                EVAL(px, py, pz, d);                                                  \
                const int16 hit = (d <= (TLIM)) & (cx <= x1) & (cy <= y1);            \
                float td[16]; int th[16];                                             \
                *(float16*)td = d; *(int16*)th = hit;                                 \
                for (int l = 0; l < 16; ++l) {                                        \
                    if (th[l]) {                                                      \
                        const int c = (bx + (l & 3)) + ncx * ((by + (l >> 2)) + ncy * cz); \
                        hitcell[pos] = c;                                             \
                        hitslot[pos] = VV_ATOMIC_INC(&counts[c]);                     \
                        hitd[pos] = HITD(td[l]);                                      \
                        ++pos;                                                        \
                        if (td[l] <= (RBLIM)) core[c] = 1;                            \
                    }                                                                 \
                }                                                                     \
            }                                                                         \
        }                                                                             \
    }                                                                                 \
    nhits[i] = pos - pos0;                                                            \
} while (0)

/* Binning, pass 2 (after the scan of the counts): scatter the hits into the cell lists. */
__kernel void bin_fill(const int n, __global const uint* hitoff, __global const uint* nhits,
                       __global const uint* hitcell, __global const uint* hitslot,
                       __global const float* hitd, __global const uint* offsets,
                       __global int* lists, __global float* listd)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const uint a = hitoff[i], b = a + nhits[i];
    for (uint k = a; k < b; ++k) {
        const uint at = offsets[hitcell[k]] + hitslot[k];
        lists[at] = i;
        listd[at] = hitd[k];
    }
}

/* BI: the item of the cell list [A, B) nearest the cell centre (ties: the lower index), or -1 */
#define NEAREST_LISTED(A, B, BI) do {                                                 \
    float nl_best = VV_BIG; BI = -1;                                                  \
    for (uint k = (A); k < (B); ++k) {                                                \
        const float d = listd[k]; const int i = lists[k];                             \
        if (d < nl_best || (d == nl_best && i < BI)) { nl_best = d; BI = i; }         \
    }                                                                                 \
} while (0)

/* Along the row starting at ROW: g = squared distance (world, cell width WX) to the
 * nearest core cell in x, idx = that cell packed (or -1, g = VV_BIG). */
#define NEAREST_CORE_ROW(ROW, WX, CY, CZ) do {                                        \
    int last = -1;                                                                    \
    for (int cx = 0; cx < ncx; ++cx) {                                                \
        last = core[(ROW) + cx] ? cx : last;                                          \
        idx[(ROW) + cx] = last;                                                       \
    }                                                                                 \
    last = -1;                                                                        \
    for (int cx = ncx - 1; cx >= 0; --cx) {                                           \
        last = core[(ROW) + cx] ? cx : last;                                          \
        const int fwd = idx[(ROW) + cx];                                              \
        int best = fwd;                                                               \
        if (last >= 0 && (fwd < 0 || last - cx < cx - fwd)) best = last;              \
        const float dd = (float)(best - cx) * (WX);                                   \
        g[(ROW) + cx] = best < 0 ? VV_BIG : dd * dd;                                  \
        idx[(ROW) + cx] = best < 0 ? -1 : VV_PACK(best, (CY), (CZ));                  \
    }                                                                                 \
} while (0)

/* 1D lower envelope along one axis: out[q] = min_p (f[p] + w2 (q - p)^2), carrying the
 * nearest cell index; leaves f, id, v (the envelope's parabolas), zb and kk for the caller. */
#define FH_PASS(N, STRIDE, BASE, W2)                                                   \
    float f[MAXN]; int id[MAXN]; int v[MAXN]; float zb[MAXN + 1];                     \
    for (int q = 0; q < (N); ++q) { f[q] = g[(BASE) + q * (STRIDE)];                  \
                                    id[q] = idx[(BASE) + q * (STRIDE)]; }             \
    int kk = -1;                                                                      \
    for (int q = 0; q < (N); ++q) {                                                   \
        if (f[q] >= VV_BIG) continue;                                                 \
        if (kk < 0) { kk = 0; v[0] = q; zb[0] = -VV_BIG; zb[1] = VV_BIG; continue; }  \
        float s;                                                                      \
        for (;;) {                                                                    \
            const int p = v[kk];                                                      \
            s = ((f[q] + (W2) * q * q) - (f[p] + (W2) * p * p)) / (2.0f * (W2) * (q - p)); \
            if (s <= zb[kk] && kk > 0) { --kk; continue; }                            \
            break;                                                                    \
        }                                                                             \
        if (s <= zb[kk]) { v[kk] = q; zb[kk + 1] = VV_BIG; continue; }                \
        ++kk; v[kk] = q; zb[kk] = s; zb[kk + 1] = VV_BIG;                             \
    }

/* After FH_PASS: write the lower envelope back along the same line (a middle pass: the
 * squared distance g and the nearest site's idx of each of the N cells). */
#define FH_WRITE(N, STRIDE, BASE, W2) {                                                \
    int j = 0;                                                                        \
    for (int q = 0; q < (N); ++q) {                                                   \
        float out = VV_BIG; int oid = -1;                                             \
        if (kk >= 0) {                                                                \
            while (zb[j + 1] < q) ++j;                                                \
            const float dq = (float)(q - v[j]);                                       \
            out = (W2) * dq * dq + f[v[j]];                                           \
            oid = id[v[j]];                                                           \
        }                                                                             \
        g[(BASE) + q * (STRIDE)] = out;                                               \
        idx[(BASE) + q * (STRIDE)] = oid;                                             \
    } }

/* The last pass along z (after FH_PASS of column (cx, cy)): per cell q the nearest core
 * cell's index ``near`` (-1: none) and centre distance ``D``, and the lower bound
 * G = max(T, min(D - RB, Bd)) (Bd: the distance to the grid's boundary when ``outside``:
 * the surface may lie beyond it), stored in cellG; BODY runs after, per cell c. */
#define EDT_Z_CELLS(BODY) {                                                            \
    float bdxy = VV_BIG;                                                              \
    if (outside) {                                                                    \
        const float ax = 4.0f * hx * (cx < ncx - 1 - cx ? cx : ncx - 1 - cx) + 2.0f * hx; \
        const float ay = 4.0f * hy * (cy < ncy - 1 - cy ? cy : ncy - 1 - cy) + 2.0f * hy; \
        bdxy = ax < ay ? ax : ay;                                                     \
    }                                                                                 \
    int j = 0;                                                                        \
    for (int q = 0; q < ncz; ++q) {                                                   \
        const int c = base + q * stride;                                              \
        int near = -1;                                                                \
        if (kk >= 0) { while (zb[j + 1] < q) ++j; near = id[v[j]]; }                  \
        float D = VV_BIG;                                                             \
        int nx_ = 0, ny_ = 0, nz_ = 0;                                                \
        if (near >= 0) {                                                              \
            nx_ = near & 1023; ny_ = (near >> 10) & 1023; nz_ = near >> 20;           \
            const float dx = (float)(nx_ - cx) * 4.0f * hx;                           \
            const float dy = (float)(ny_ - cy) * 4.0f * hy;                           \
            const float dz = (float)(nz_ - q) * 4.0f * hz;                            \
            D = VV_SQRT1(dx * dx + dy * dy + dz * dz);                                \
        }                                                                             \
        float L = D - RB;                                                             \
        if (outside) {                                                                \
            const float az = 4.0f * hz * (q < ncz - 1 - q ? q : ncz - 1 - q) + 2.0f * hz; \
            const float bd = bdxy < az ? bdxy : az;                                   \
            L = L < bd ? L : bd;                                                      \
        }                                                                             \
        cellG[c] = L > T ? L : T;                                                     \
        BODY                                                                          \
    } }

/* The first pass along x, a work-item per (cy, cz) row: per cell cx, bi = its nearest
 * listed item (NEAREST_LISTED; -1: an empty list) and BODY; then AFTER, then the nearest
 * core cell along x (NEAREST_CORE_ROW, cell width WX). */
#define EDT_X_ROW(WX, BODY, AFTER) {                                                   \
    const int cy = get_global_id(0), cz = get_global_id(1);                           \
    if (cy >= ncy || cz >= ncz) return;                                               \
    const int row = CELL_IDX(0, cy, cz);                                              \
    for (int cx = 0; cx < ncx; ++cx) {                                                \
        int bi;                                                                       \
        NEAREST_LISTED(offsets[row + cx], offsets[row + cx + 1], bi);                 \
        BODY                                                                          \
    }                                                                                 \
    AFTER                                                                             \
    NEAREST_CORE_ROW(row, WX, cy, cz); }

/* The arguments of bin_count after the primitives (float16 records) and their count. */
#define BIN_COUNT_ARGS                                                                 \
    __global const int* boxes, __global const uint* hitoff, const int ncx, const int ncy, \
    const float hx, const float hy, const float hz, const float T, const float RB,    \
    __global uint* counts, __global uchar* core, __global uint* hitcell,              \
    __global uint* hitslot, __global float* hitd, __global uint* nhits

#endif /* VV_CELL_EDT_H */
