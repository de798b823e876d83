/* cell_edt.h -- what the cell-grid distance transforms of sdf.cl (segments) and mesh_sdf.cl
 * (triangles) share: cells of 4^3 voxels indexed cx + ncx (cy + ncy cz) (the kernel's ncx,
 * ncy in scope), a cell packed in one int, the nearest listed item of a cell's list, the
 * nearest core cell along a row, and the 1D lower envelope of parabolas
 * (Felzenszwalb & Huttenlocher 2012) of the y and z passes. */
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

#endif /* VV_CELL_EDT_H */
