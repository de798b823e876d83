/* closest.cl -- the nearest vessel edge and its exact signed distance at arbitrary points
 * (SkeletonSDF.closest_segment), on the SDF's grid of cells of 4^3 voxels.
 *
 * Candidate lists (kernels closest_dmin, closest_count, closest_fill, closest_sort; built on
 * demand for the cells that hold query points, rebuilt for the union when a later call
 * brings new cells: closest_missing): for every such cell c (centre c = ((4 cx + 1.5) hx,
 * ...), box [4 cx - 0.5, 4 cx + 3.5] hx per axis, half diagonal RP = 2 |h|) the list holds
 * exactly the segments e with
 *     d_e(c) <= L_c = dmin(c) + 2 RP (+ rounding margins),
 * SORTED by d_e(c) (int2 entries: segment index, float bits of d_e(c)). The distance is
 * 1-Lipschitz, so a point p of the box (|p - c| <= RP) has its nearest segment in the list:
 * d(p) <= dmin(c) + RP, and every unlisted e has d_e(p) >= d_e(c) - RP > dmin(c) + RP.
 * More generally, for any p and any prefix of the list that ends before entry k, every
 * segment not evaluated has d_e(p) >= d_k - |p - c| (or L_c - |p - c| after the last entry);
 * a lane is certified exact once that bound exceeds its best distance B by EPS (the float32
 * margin): B + |p - c| + EPS <= d_k. The lists are built with cluster pruning over all
 * segments (below), dmin first (starting from the SDF's nearest-listed or far-field
 * segment of the cell, an upper bound), then counted, scanned, filled and sorted.
 *
 * Query (closest_locate, closest_rank, closest_prefix, the device scan, closest_place,
 * closest_blocks, closest_query, closest_gather): the points are grouped by cell on the
 * device, a counting sort without atomics (atomic increments from two cores on the shared
 * counters cost 4x the rest of the grouping here): each of K chunks of consecutive points
 * ranks its points per cell in its own row of counters, the rows become per-cell prefixes,
 * an exclusive scan of the cells' totals padded to multiples of 16 gives the cells' blocks,
 * and each point goes to poff[cell] + prefix[chunk][cell] + rank (deterministic: input order
 * within a cell). A work-item then takes 16 points of ONE cell as the lanes of a float16 and
 * walks that cell's sorted list, stopping when no lane can improve or lacks certification.
 * Lanes not certified at the end (points outside the grid's cells) fall back to the cluster
 * pruning over all segments with their B as upper bound. The results, written in block
 * order, are gathered back into the caller's order (double / long outputs where the device
 * has fp64).
 *
 * Cluster pruning (clusters.h): the segments, in a Morton order of their midpoints (the
 * records here are permuted into that order by the host), form clusters of 16 with a
 * bounding sphere each (centre, radius: of the members' bounding spheres, the hull of a
 * segment's two spheres); a cluster or a segment is visited only where its sphere comes
 * within a lane's reach.
 */
#include "sphere_cone.h"
#include "clusters.h"

#ifdef VV_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double vv_in_t;
typedef double vv_dist_t;
typedef long vv_id_t;
#else
typedef float vv_in_t;
typedef float vv_dist_t;
typedef int vv_id_t;
#endif

#define CL_IDX(cx, cy, cz) ((cx) + ncx * ((cy) + ncy * (cz)))

/* A work-item of the list build: the 16 cells (bx .. bx + 3, by .. by + 3, cz) as lanes,
 * their centres (PX, PY, pz) and cid (the cell, or -1 outside the grid or not wanted). */
#define CELL_LANES                                                                      \
    const int bx = 4 * (int)get_global_id(0), by = 4 * (int)get_global_id(1);          \
    const int cz = (int)get_global_id(2);                                               \
    if (bx >= ncx || by >= ncy || cz >= ncz) return;                                    \
    const int16 LXI = (int16)(0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3);          \
    const int16 LYI = (int16)(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3);          \
    const int16 lcx = LXI + bx, lcy = LYI + by;                                         \
    const int16 VALID = (lcx < ncx) & (lcy < ncy);                                      \
    const float16 PX = (4.0f * VV_CVT_F16(lcx) + 1.5f) * hx;                            \
    const float16 PY = (4.0f * VV_CVT_F16(lcy) + 1.5f) * hy;                            \
    const float pz = (4.0f * cz + 1.5f) * hz;                                           \
    int cid[16]; { int16 t_ = VALID ? lcx + ncx * (lcy + ncy * cz) : (int16)(-1);       \
                   *(int16*)cid = t_; }                                                 \
    for (int l_ = 0; l_ < 16; ++l_) cid[l_] = cid[l_] >= 0 && want[cid[l_]] ? cid[l_] : -1;

/* List build, pass 1: L_c = dmin(c) + PAD per cell, dmin by cluster pruning from the upper
 * bound of the SDF's segment of the cell (cellseg: the nearest listed segment of a listed
 * cell, the far-field segment of an empty one; segindex maps edge ids to records). */
__kernel void closest_dmin(__global const float16* segs, __global const float4* spheres,
                           __global const float4* clusters, const int nclusters,
                           const int nseg, __global const uchar* want,
                           __global const int* cellseg,
                           __global const int* segindex,
                           const int ncx, const int ncy, const int ncz,
                           const float hx, const float hy, const float hz, const float PAD,
                           __global float* cellL)
{
    CELL_LANES
    float u[16];
    {
        float tx[16], ty[16];
        *(float16*)tx = PX; *(float16*)ty = PY;
        for (int l = 0; l < 16; ++l) {
            const int e = cid[l] >= 0 ? cellseg[cid[l]] : -1;
            const int k = e >= 0 ? segindex[e] : -1;
            float d = VV_BIG;
            if (k >= 0) {
                const float16 S = segs[k];
                SC_DIST(float, int, VV_SQRT1, S, tx[l], ty[l], pz, d);
            }
            u[l] = cid[l] >= 0 ? d : -VV_BIG;
        }
    }
    float16 B = *(float16*)u;
    VISIT_NEAR(PX, PY, pz, B, j, S, d, {
        B = d < B ? d : B;
    });
    *(float16*)u = B + PAD;
    for (int l = 0; l < 16; ++l)
        if (cid[l] >= 0) cellL[cid[l]] = u[l];
}

/* List build, pass 2: the number of segments with d_e(c) <= L_c. */
__kernel void closest_count(__global const float16* segs, __global const float4* spheres,
                            __global const float4* clusters, const int nclusters,
                            const int nseg, __global const uchar* want,
                            const int ncx, const int ncy, const int ncz,
                            const float hx, const float hy, const float hz,
                            __global const float* cellL, __global uint* counts)
{
    CELL_LANES
    float u[16];
    for (int l = 0; l < 16; ++l) u[l] = cid[l] >= 0 ? cellL[cid[l]] : -VV_BIG;
    const float16 L = *(float16*)u;
    int16 n = (int16)(0);
    VISIT_NEAR(PX, PY, pz, L, j, S, d, {
        n -= (d <= L);
    });
    int tn[16];
    *(int16*)tn = n;
    for (int l = 0; l < 16; ++l)
        if (cid[l] >= 0) counts[cid[l]] = (uint)tn[l];
}

/* List build, pass 3: the lists (unsorted). */
__kernel void closest_fill(__global const float16* segs, __global const float4* spheres,
                           __global const float4* clusters, const int nclusters,
                           const int nseg, __global const uchar* want,
                           const int ncx, const int ncy, const int ncz,
                           const float hx, const float hy, const float hz,
                           __global const float* cellL, __global const uint* offsets,
                           __global int2* entries)
{
    CELL_LANES
    float u[16];
    uint base[16], fill[16], cap[16];
    for (int l = 0; l < 16; ++l) {
        u[l] = cid[l] >= 0 ? cellL[cid[l]] : -VV_BIG;
        base[l] = cid[l] >= 0 ? offsets[cid[l]] : 0u;
        cap[l] = cid[l] >= 0 ? offsets[cid[l] + 1] - base[l] : 0u;  /* the count's */
        fill[l] = 0u;
    }
    const float16 L = *(float16*)u;
    VISIT_NEAR(PX, PY, pz, L, j, S, d, {
        const int16 hit = d <= L;
        int any; ANY16(hit, any);
        if (any) {
            float td[16]; int th[16];
            *(float16*)td = d; *(int16*)th = hit;
            for (int l = 0; l < 16; ++l) {
                if (!th[l] || fill[l] >= cap[l]) continue;
                entries[base[l] + fill[l]++] = (int2)(j, as_int(td[l]));
            }
        }
    });
}

/* List build, pass 4: each cell's list sorted by (d_e(c), segment), a total order, as
 * 64-bit keys (the float's bits made monotonic, then the index): lists of up to 128 entries
 * by insertion in private memory, longer ones by a Shell sort in place (Ciura's gaps). */
#define VV_KEY(E) ((((ulong)(((E).y & 0x80000000) ? ~(uint)(E).y                      \
                                                 : ((uint)(E).y | 0x80000000u))) << 32)  \
                   | (ulong)(uint)(E).x)
__kernel void closest_sort(__global const uint* offsets, const int ncells,
                           __global int2* entries)
{
    const int c = get_global_id(0);
    if (c >= ncells) return;
    const uint a = offsets[c], n = offsets[c + 1] - a;
    __global int2* E = entries + a;
    if (n <= 128u) {
        ulong key[128];
        for (uint k = 0; k < n; ++k) {
            const ulong v = VV_KEY(E[k]);
            uint m = k;
            while (m > 0 && key[m - 1] > v) { key[m] = key[m - 1]; --m; }
            key[m] = v;
        }
        for (uint k = 0; k < n; ++k) {
            const uint hi = (uint)(key[k] >> 32);
            const uint bits = (hi & 0x80000000u) ? (hi & 0x7fffffffu) : ~hi;
            E[k] = (int2)((int)(uint)key[k], (int)bits);
        }
        return;
    }
    const uint gaps[9] = {1750u, 701u, 301u, 132u, 57u, 23u, 10u, 4u, 1u};
    for (int g = 0; g < 9; ++g) {
        const uint gap = gaps[g];
        for (uint k = gap; k < n; ++k) {
            const int2 e = E[k];
            const ulong v = VV_KEY(e);
            uint m = k;
            while (m >= gap && VV_KEY(E[m - gap]) > v) {
                E[m] = E[m - gap];
                m -= gap;
            }
            E[m] = e;
        }
    }
}

/* The cell (nearest centre, clamped to the grid) of local point (X, Y, Z). */
#define POINT_CELL(X, Y, Z, C) do {                                                     \
    int cx_ = (int)VV_FLOOR1(((X) / hx + 0.5f) * 0.25f);                                \
    int cy_ = (int)VV_FLOOR1(((Y) / hy + 0.5f) * 0.25f);                                \
    int cz_ = (int)VV_FLOOR1(((Z) / hz + 0.5f) * 0.25f);                                \
    cx_ = cx_ < 0 ? 0 : (cx_ >= ncx ? ncx - 1 : cx_);                                   \
    cy_ = cy_ < 0 ? 0 : (cy_ >= ncy ? ncy - 1 : cy_);                                   \
    cz_ = cz_ < 0 ? 0 : (cz_ >= ncz ? ncz - 1 : cz_);                                   \
    C = CL_IDX(cx_, cy_, cz_);                                                          \
} while (0)

/* Grouping, pass 1: 16 points per work-item (three 16-element loads of the (M, 3) input, a
 * transpose; vv_in_t float where the device has no fp64 and the host made them local): the
 * local float32 coordinates and the cell of each point (as four arrays, in input order).
 * far[0] = 1 when some point lies farther than lim from the origin on an axis (the host
 * redoes those in float64). */
#ifdef VV_FP64
typedef double16 vv_in16_t;
#define VV_TO_F16(V) VV_CVT_D2F16(V)
#ifdef VV_POCL
#define VV_CVT_D2F16(v) __builtin_convertvector((v), float16)
#else
#define VV_CVT_D2F16(v) convert_float16(v)
#endif
#else
typedef float16 vv_in16_t;
#define VV_TO_F16(V) (V)
#endif
#ifdef VV_POCL
typedef vv_in_t vv_in16u_t __attribute__((ext_vector_type(16), aligned(sizeof(vv_in_t))));
#define VV_LOAD16U(P) ((vv_in16_t)(*(__global const vv_in16u_t*)(P)))
#else
#define VV_LOAD16U(P) vload16(0, (P))
#endif

__kernel void closest_locate(__global const vv_in_t* pts, __global const vv_in_t* tail,
                             const int nfull, const int npts,
                             const vv_in_t ox, const vv_in_t oy, const vv_in_t oz,
                             const float hx, const float hy, const float hz,
                             const int ncx, const int ncy, const int ncz, const float lim,
                             __global float16* lx, __global float16* ly, __global float16* lz,
                             __global int16* lc, __global int* far)
{
    const int i = get_global_id(0);
    if (16 * i >= npts) return;
    /* full blocks from pts (the caller's array in place, aligned to its element only:
     * unaligned vector loads), the last partial one from tail (16 points, padded by the
     * host with copies of its first); a pointer select, no branch: no load can stray */
    __global const vv_in_t* P = i < nfull ? pts + 48 * (size_t)i : tail;
    const vv_in16_t a = VV_LOAD16U(P), b = VV_LOAD16U(P + 16), c = VV_LOAD16U(P + 32);
    const vv_in16_t X = (vv_in16_t)(a.s0, a.s3, a.s6, a.s9, a.sc, a.sf, b.s2, b.s5, b.s8, b.sb,
                                    b.se, c.s1, c.s4, c.s7, c.sa, c.sd);
    const vv_in16_t Y = (vv_in16_t)(a.s1, a.s4, a.s7, a.sa, a.sd, b.s0, b.s3, b.s6, b.s9, b.sc,
                                    b.sf, c.s2, c.s5, c.s8, c.sb, c.se);
    const vv_in16_t Z = (vv_in16_t)(a.s2, a.s5, a.s8, a.sb, a.se, b.s1, b.s4, b.s7, b.sa, b.sd,
                                    c.s0, c.s3, c.s6, c.s9, c.sc, c.sf);
    const float16 x = VV_TO_F16(X - ox), y = VV_TO_F16(Y - oy), z = VV_TO_F16(Z - oz);
    /* the cell of the nearest centre: floor((p / h + 0.5) / 4), clamped (the float of a
     * NaN or huge coordinate is clamped too) */
    const float16 fx = (x / hx + 0.5f) * 0.25f, fy = (y / hy + 0.5f) * 0.25f;
    const float16 fz = (z / hz + 0.5f) * 0.25f;
    const float16 gx = fx < -1.0f ? -1.0f : (fx > 1.0e6f ? 1.0e6f : fx);
    const float16 gy = fy < -1.0f ? -1.0f : (fy > 1.0e6f ? 1.0e6f : fy);
    const float16 gz = fz < -1.0f ? -1.0f : (fz > 1.0e6f ? 1.0e6f : fz);
    int16 cx = VV_CVT_I16(gx + 1.0f) - 1, cy = VV_CVT_I16(gy + 1.0f) - 1;
    int16 cz = VV_CVT_I16(gz + 1.0f) - 1;
    cx = cx < 0 ? 0 : (cx >= ncx ? ncx - 1 : cx);
    cy = cy < 0 ? 0 : (cy >= ncy ? ncy - 1 : cy);
    cz = cz < 0 ? 0 : (cz >= ncz ? ncz - 1 : cz);
    const int16 cell = cx + ncx * (cy + ncy * cz);
    const float16 ax = x < 0.0f ? -x : x, ay = y < 0.0f ? -y : y, az = z < 0.0f ? -z : z;
    const int16 isfar = (ax > lim) | (ay > lim) | (az > lim);
    int anyfar; ANY16(isfar, anyfar);
    if (anyfar) far[0] = 1;
    lx[i] = x; ly[i] = y; lz[i] = z; lc[i] = cell;
}

/* Grouping, pass 2 (no atomics): the points in K chunks of `chunk` consecutive points, one
 * work-item per chunk counting into its own row of cnt (K x ncells, zeroed): slot = the
 * point's rank among the chunk's points of its cell, in input order. */
__kernel void closest_rank(__global const int* lc, const int npts, const int chunk,
                           const int ncells, __global uint* cnt, __global uint* slot)
{
    const int k = get_global_id(0);
    const int a = k * chunk;
    if (a >= npts) return;
    const int b = npts - a < chunk ? npts : a + chunk;
    __global uint* row = cnt + (size_t)k * ncells;
    for (int i = a; i < b; ++i) slot[i] = row[lc[i]]++;
}

/* Per cell: the chunks' counts become their exclusive prefix (the chunk's first place in
 * the cell), counts[c] the cell's total, padded[c] that rounded up to a multiple of 16 (a
 * block never spans two cells); entry ncells is 0, so the scan ends with the padded total. */
__kernel void closest_prefix(__global uint* cnt, const int nchunks, const int ncells,
                             __global uint* counts, __global uint* padded)
{
    const int c = get_global_id(0);
    if (c > ncells) return;
    uint acc = 0u;
    if (c < ncells)
        for (int k = 0; k < nchunks; ++k) {
            const uint v = cnt[(size_t)k * ncells + c];
            cnt[(size_t)k * ncells + c] = acc;
            acc += v;
        }
    counts[c] = acc;
    padded[c] = (acc + 15u) & ~15u;
}

/* Grouping, pass 3: each point (local coordinates and its index) into its cell's blocks;
 * slot becomes the point's position there (for closest_gather). */
__kernel void closest_place(__global const float* lx, __global const float* ly,
                            __global const float* lz, __global const int* lc,
                            __global uint* slot, const int npts, const int chunk,
                            const int ncells, __global const uint* cnt,
                            __global const uint* poff, __global float4* sorted)
{
    const int i = get_global_id(0);
    if (i >= npts) return;
    const int c = lc[i];
    const uint at = poff[c] + cnt[(size_t)(i / chunk) * ncells + c] + slot[i];
    sorted[at] = (float4)(lx[i], ly[i], lz[i], as_float(i));
    slot[i] = at;
}

/* Cells holding points without a list: want = built | occupied, missing[0] = 1 if any. */
__kernel void closest_missing(__global const uint* counts, __global const uchar* built,
                              const int ncells, __global uchar* want, __global int* missing)
{
    const int c = get_global_id(0);
    if (c >= ncells) return;
    const int occupied = counts[c] > 0u;
    want[c] = built[c] | (uchar)occupied;
    if (occupied && !built[c]) missing[0] = 1;
}

/* The cell of every block. */
__kernel void closest_blocks(__global const uint* poff, const int ncells, __global int* bcell)
{
    const int c = get_global_id(0);
    if (c >= ncells) return;
    for (uint b = poff[c] >> 4; b < poff[c + 1] >> 4; ++b) bcell[b] = c;
}

/* The query: one block of 16 points of one cell per work-item (see the head comment). */
__kernel void closest_query(__global const float16* sorted, __global const int* bcell,
                            __global const uint* counts, __global const uint* poff,
                            const int ncells, const int ncx, const int ncy,
                            const float hx, const float hy, const float hz, const float EPS,
                            __global const int2* entries, __global const uint* eoff,
                            __global const float* cellL,
                            __global const float16* segs, __global const float4* spheres,
                            __global const float4* clusters, const int nclusters,
                            const int nseg,
#ifdef VV_SCATTER_OUT
                            __global vv_dist_t* dist, __global vv_id_t* segout)
#else
                            __global float16* result)
#endif
{
    const int b = get_global_id(0);
    const uint start = 16u * (uint)b;
    if (start >= poff[ncells]) return;
    const int c = bcell[b];
    const uint left = counts[c] - (start - poff[c]);
    const int nv = left < 16u ? (int)left : 16;
    const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    const int16 pad = lane >= nv;
    const float16 q0 = sorted[4 * b], q1 = sorted[4 * b + 1], q2 = sorted[4 * b + 2];
    const float16 q3 = sorted[4 * b + 3];
    float16 px = (float16)(q0.s048c, q1.s048c, q2.s048c, q3.s048c);
    float16 py = (float16)(q0.s159d, q1.s159d, q2.s159d, q3.s159d);
    float16 pz = (float16)(q0.s26ae, q1.s26ae, q2.s26ae, q3.s26ae);
    int its[16];
    *(int16*)its = as_int16((float16)(q0.s37bf, q1.s37bf, q2.s37bf, q3.s37bf));
    px = pad ? (float16)(px.s0) : px;
    py = pad ? (float16)(py.s0) : py;
    pz = pad ? (float16)(pz.s0) : pz;
    const int ccz = c / (ncx * ncy), cr = c - ccz * ncx * ncy;
    const int ccy = cr / ncx, ccx = cr - ccy * ncx;
    const float16 dx = px - (4.0f * ccx + 1.5f) * hx, dy = py - (4.0f * ccy + 1.5f) * hy;
    const float16 dz = pz - (4.0f * ccz + 1.5f) * hz;
    /* |p - c| plus the rounding margin: EPS and 2e-6 of the lane's coordinates */
    const float16 apx = px < 0.0f ? -px : px, apy = py < 0.0f ? -py : py;
    const float16 apz = pz < 0.0f ? -pz : pz;
    const float16 rE = VV_SQRT16(dx * dx + dy * dy + dz * dz) + EPS
                       + 2e-6f * (apx + apy + apz);
    float16 B = (float16)(VV_BIG);
    int16 BS = (int16)(-1);
    const uint ka = eoff[c], kb = eoff[c + 1];
    float dstop = cellL[c];
    for (uint k = ka; k < kb; ++k) {
        const int2 E = entries[k];
        const float dk = as_float(E.y);
        const int16 act = B + rE >= dk;  /* lanes that may still improve or lack a proof */
        int any; ANY16(act, any);
        if (!any) { dstop = dk; break; }
        const float16 S = segs[E.x];
        float16 d;
        SC_DIST(float16, int16, VV_SQRT16, S, px, py, pz, d);
        const int16 m = d < B;
        B = m ? d : B;
        BS = m ? (int16)(as_int(S.sf)) : BS;
    }
    const int16 cert = B + rE <= dstop;
    int all; ALL16(cert, all);
    if (!all) {  /* outside the grid's cells: cluster pruning with B as the upper bound */
        float16 R = cert ? (float16)(-VV_BIG) : B;
        VISIT_NEAR(px, py, pz, R, j, S, d, {
            const int16 m = d < R;
            R = m ? d : R;
            B = m ? d : B;
            BS = m ? (int16)(as_int(S.sf)) : BS;
        });
    }
#ifdef VV_SCATTER_OUT
    float tb[16]; int ts[16];
    *(float16*)tb = B; *(int16*)ts = BS;
    for (int l = 0; l < nv; ++l) {
        const int at = its[l];
        dist[at] = (vv_dist_t)tb[l];
        segout[at] = (vv_id_t)ts[l];
    }
#else
    /* in block order (full 64-byte stores); closest_gather puts them in input order */
    const float16 bs = as_float16(BS);
    result[2 * b] = (float16)(B.s0, bs.s0, B.s1, bs.s1, B.s2, bs.s2, B.s3, bs.s3,
                              B.s4, bs.s4, B.s5, bs.s5, B.s6, bs.s6, B.s7, bs.s7);
    result[2 * b + 1] = (float16)(B.s8, bs.s8, B.s9, bs.s9, B.sa, bs.sa, B.sb, bs.sb,
                                  B.sc, bs.sc, B.sd, bs.sd, B.se, bs.se, B.sf, bs.sf);
#endif
}

/* The results of closest_query back in input order (a gather: one 8-byte read per point). */
__kernel void closest_gather(__global const uint* at, __global const float2* result,
                             const int npts, __global vv_dist_t* dist, __global vv_id_t* segout)
{
    const int i = get_global_id(0);
    if (i >= npts) return;
    const float2 r = result[at[i]];
    dist[i] = (vv_dist_t)r.x;
    segout[i] = (vv_id_t)as_int(r.y);
}
