/* trace.cl -- hybrid exact sphere tracing (S3) of a SkeletonSDF into a G-buffer.
 *
 * Hart 1996 sphere tracing; the hybrid rule of Lichtenberg et al. (VCBM 2019, section 3.2):
 * step with the trilinear sample of the SDF volume far from the surface, and near it with
 * the exact sphere-cone distance of the segments listed in the current grid cell.
 *
 * Everything is in the grid's local coordinates (world = origin + local). Pixel (i, j) of a
 * w x h image (row 0 at the bottom, index i + w j) has NDC x = 2 (i + 0.5) / w - 1 etc.;
 * its ray starts at N0 + x NX + y NY (on the near plane) with direction
 * normalize(D0 + x DX + y DY). The host computes these six vectors from VTK's matrices.
 *
 * Safe steps (every one is a lower bound of the true distance d, so no surface is skipped):
 *   - The volume holds exact values where |d| < T - |v - c| and lower bounds elsewhere,
 *     and the SDF is 1-Lipschitz, so the trilinear sample s at p satisfies
 *     s <= d(p) + sum_k w_k |v_k - p| <= d(p) + |h| / 2 (Cauchy-Schwarz): s - |h|/2 is safe.
 *   - The list of the cell c containing p holds every segment with d_e(c) <= T, so
 *     d(p) >= min(U, T - |p - c|) with U the list's minimum (exact where U is smaller).
 * Near the surface (s <= HYB) the step is max of both bounds; the ray hits when U < eps,
 * eps = EPSR * (FP0 + FP1 t) (a fraction of the pixel footprint at t). Then NREF Newton
 * steps on the exact union distance (along the ray, with the hit segment's normal) bring
 * the depth error far below eps.
 *
 * Per ray also: dmin / tmin, the smallest step distance passed and its t (silhouettes), and
 * cmin / ctmin, the same but updated only where the distance would grow at the next step
 * (the seed's inner-contour rule, section 5), among exact steps (the switch from exact to
 * trilinear steps counts as growing), so the approach to the hit itself never counts.
 *
 * Built with -DVV_GRID (Tracer kernel "grid"), trace_tile uses the tracer's own fine cells
 * (2^3 voxels, trace_grid.cl) instead of the volume: the far-field step is FB - |p - c'|
 * (FB a lower bound of the distance at the fine centre c', exact where its list is not
 * empty: one gather instead of eight, no |h|/2 loss); below HYB the lanes evaluate the
 * sorted fine lists, each list stopped at the first entry d_k with d_k - |p - c'| >= U for
 * every lane it serves (R = d_k - |p - c'| then bounds the unseen segments), and a lane
 * leaves the list passes as soon as its bound is exact (U <= R) or a far step (>= HYB).
 */
#include "sphere_cone.h"

#define FK 2  /* fine cell edge in voxels (trace_grid.cl) */
#define FK_C (0.5f * (FK - 1))
#define FK_I (1.0f / FK)
#define VV_MIN(a, b) ((a) < (b) ? (a) : (b))
#define VV_MAX(a, b) ((a) > (b) ? (a) : (b))

/* Trilinear sample of the volume at local (PX, PY, PZ), clamped to the grid. */
#define TRILINEAR(PX, PY, PZ, OUT) do {                                                   \
    float tl_u = (PX) * ihx, tl_v = (PY) * ihy, tl_w = (PZ) * ihz;                        \
    tl_u = tl_u < 0.0f ? 0.0f : (tl_u > mx ? mx : tl_u);                                  \
    tl_v = tl_v < 0.0f ? 0.0f : (tl_v > my ? my : tl_v);                                  \
    tl_w = tl_w < 0.0f ? 0.0f : (tl_w > mz ? mz : tl_w);                                  \
    int tl_i = (int)tl_u, tl_j = (int)tl_v, tl_k = (int)tl_w;                             \
    tl_i = tl_i > nx - 2 ? nx - 2 : tl_i;                                                 \
    tl_j = tl_j > ny - 2 ? ny - 2 : tl_j;                                                 \
    tl_k = tl_k > nz - 2 ? nz - 2 : tl_k;                                                 \
    const float tl_fx = tl_u - (float)tl_i, tl_fy = tl_v - (float)tl_j;                   \
    const float tl_fz = tl_w - (float)tl_k;                                               \
    __global const float* tl_p = sdf + tl_i + nx * (tl_j + ny * tl_k);                    \
    const int tl_sy = nx, tl_sz = nx * ny;                                                \
    const float tl_c00 = tl_p[0] + tl_fx * (tl_p[1] - tl_p[0]);                           \
    const float tl_c10 = tl_p[tl_sy] + tl_fx * (tl_p[tl_sy + 1] - tl_p[tl_sy]);           \
    const float tl_c01 = tl_p[tl_sz] + tl_fx * (tl_p[tl_sz + 1] - tl_p[tl_sz]);           \
    const float tl_c11 = tl_p[tl_sz + tl_sy] + tl_fx * (tl_p[tl_sz + tl_sy + 1]           \
                                                      - tl_p[tl_sz + tl_sy]);             \
    const float tl_c0 = tl_c00 + tl_fy * (tl_c10 - tl_c00);                               \
    const float tl_c1 = tl_c01 + tl_fy * (tl_c11 - tl_c01);                               \
    OUT = tl_c0 + tl_fz * (tl_c1 - tl_c0);                                                \
} while (0)

/* Cell of local point P (cells of 4^3 voxels, boxes [4c - 0.5, 4c + 3.5] voxels), clamped;
 * sets CI (cell index) and R2 (squared distance to the cell centre). */
#define CELL_OF(PX, PY, PZ, CI, R2) do {                                                  \
    float cf_f; int cf_x, cf_y, cf_z;                                                     \
    cf_f = ((PX) * ihx + 0.5f) * 0.25f; cf_x = (int)VV_FLOOR1(cf_f);                      \
    cf_f = ((PY) * ihy + 0.5f) * 0.25f; cf_y = (int)VV_FLOOR1(cf_f);                      \
    cf_f = ((PZ) * ihz + 0.5f) * 0.25f; cf_z = (int)VV_FLOOR1(cf_f);                      \
    cf_x = cf_x < 0 ? 0 : (cf_x >= ncx ? ncx - 1 : cf_x);                                 \
    cf_y = cf_y < 0 ? 0 : (cf_y >= ncy ? ncy - 1 : cf_y);                                 \
    cf_z = cf_z < 0 ? 0 : (cf_z >= ncz ? ncz - 1 : cf_z);                                 \
    CI = cf_x + ncx * (cf_y + ncy * cf_z);                                                \
    const float cf_dx = (PX) - (4.0f * cf_x + 1.5f) * hx;                                 \
    const float cf_dy = (PY) - (4.0f * cf_y + 1.5f) * hy;                                 \
    const float cf_dz = (PZ) - (4.0f * cf_z + 1.5f) * hz;                                 \
    R2 = cf_dx * cf_dx + cf_dy * cf_dy + cf_dz * cf_dz;                                   \
} while (0)

/* Minimum of the exact distances of cell CI's list at P: U, record index BK (-1 if empty). */
#define LIST_MIN(CI, PX, PY, PZ, U, BK) do {                                              \
    U = VV_BIG; BK = -1;                                                                  \
    const uint lm_b = offsets[(CI) + 1];                                                  \
    for (uint lm_k = offsets[CI]; lm_k < lm_b; ++lm_k) {                                  \
        const int lm_r = lists[lm_k];                                                     \
        const float16 lm_S = segs[lm_r];                                                  \
        float lm_d;                                                                       \
        SC_DIST(float, int, VV_SQRT1, lm_S, PX, PY, PZ, lm_d);                            \
        if (lm_d < U) { U = lm_d; BK = lm_r; }                                            \
    }                                                                                     \
} while (0)

/* Fine cell (2^3 voxels, see trace_grid.cl) of local point P, clamped; CI and R (the
 * distance to the fine cell centre). */
#define FCELL_OF(PX, PY, PZ, CI, R) do {                                                  \
    float fc_f; int fc_x, fc_y, fc_z;                                                     \
    fc_f = ((PX) * ihx + 0.5f) * FK_I; fc_x = (int)VV_FLOOR1(fc_f);                       \
    fc_f = ((PY) * ihy + 0.5f) * FK_I; fc_y = (int)VV_FLOOR1(fc_f);                       \
    fc_f = ((PZ) * ihz + 0.5f) * FK_I; fc_z = (int)VV_FLOOR1(fc_f);                       \
    fc_x = fc_x < 0 ? 0 : (fc_x >= nfx ? nfx - 1 : fc_x);                                 \
    fc_y = fc_y < 0 ? 0 : (fc_y >= nfy ? nfy - 1 : fc_y);                                 \
    fc_z = fc_z < 0 ? 0 : (fc_z >= nfz ? nfz - 1 : fc_z);                                 \
    CI = fc_x + nfx * (fc_y + nfy * fc_z);                                                \
    const float fc_dx = (PX) - (FK * fc_x + FK_C) * hx;                                   \
    const float fc_dy = (PY) - (FK * fc_y + FK_C) * hy;                                   \
    const float fc_dz = (PZ) - (FK * fc_z + FK_C) * hz;                                   \
    R = VV_SQRT1(fc_dx * fc_dx + fc_dy * fc_dy + fc_dz * fc_dz);                          \
} while (0)

/* Minimum U (record BK) over the sorted fine list of cell CI at P, R = |P - c'|: stops at
 * the first entry whose centre distance d_k has d_k - R >= U (no later entry can be closer),
 * so U is the exact union distance wherever U < TF - R. */
#define FLIST_MIN(CI, PX, PY, PZ, R, U, BK) do {                                          \
    U = VV_BIG; BK = -1;                                                                  \
    const uint fl_b = foffsets[(CI) + 1];                                                 \
    for (uint fl_k = foffsets[CI]; fl_k < fl_b; ++fl_k) {                                 \
        const int2 fl_e = flists[fl_k];                                                   \
        if (as_float(fl_e.y) - (R) >= U) break;                                           \
        const float16 fl_S = segs[fl_e.x];                                                \
        float fl_d;                                                                       \
        SC_DIST(float, int, VV_SQRT1, fl_S, PX, PY, PZ, fl_d);                            \
        if (fl_d < U) { U = fl_d; BK = fl_e.x; }                                          \
    }                                                                                     \
} while (0)

#ifdef VV_GRID
#define REFINE_LIST(PX, PY, PZ, U, B) do {                                                \
    int rl_ci; float rl_r;                                                                \
    FCELL_OF(PX, PY, PZ, rl_ci, rl_r);                                                    \
    FLIST_MIN(rl_ci, PX, PY, PZ, rl_r, U, B);                                             \
} while (0)
#else
#define REFINE_LIST(PX, PY, PZ, U, B) do {                                                \
    int rl_ci; float rl_r2;                                                               \
    CELL_OF(PX, PY, PZ, rl_ci, rl_r2);                                                    \
    LIST_MIN(rl_ci, PX, PY, PZ, U, B);                                                    \
} while (0)
#endif

/* Unit gradient of one sphere-cone's distance at P (analytic), into NX NY NZ. */
#define SC_NORMAL(S, PX, PY, PZ, NX, NY, NZ) do {                                         \
    const float sn_wx = (PX) - (S).s0, sn_wy = (PY) - (S).s1, sn_wz = (PZ) - (S).s2;      \
    const float sn_x = sn_wx * (S).s3 + sn_wy * (S).s4 + sn_wz * (S).s5;                  \
    const float sn_rx = sn_wx - sn_x * (S).s3, sn_ry = sn_wy - sn_x * (S).s4;             \
    const float sn_rz = sn_wz - sn_x * (S).s5;                                            \
    const float sn_cx = sn_wy * (S).s5 - sn_wz * (S).s4;                                  \
    const float sn_cy = sn_wz * (S).s3 - sn_wx * (S).s5;                                  \
    const float sn_cz = sn_wx * (S).s4 - sn_wy * (S).s3;                                  \
    const float sn_r2 = sn_cx * sn_cx + sn_cy * sn_cy + sn_cz * sn_cz;                    \
    const float sn_xb = sn_x - (S).s6;                                                    \
    const float sn_rr = (S).sc * sn_r2;                                                   \
    const int sn_ca = (sn_x < 0.0f) | ((S).sb * sn_x * sn_x < sn_rr);                     \
    const int sn_cb = (sn_xb > 0.0f) & ((S).sb * sn_xb * sn_xb > sn_rr);                  \
    float sn_gx, sn_gy, sn_gz;                                                            \
    if (sn_ca) { sn_gx = sn_wx; sn_gy = sn_wy; sn_gz = sn_wz; }                           \
    else if (sn_cb) { sn_gx = sn_wx - (S).s6 * (S).s3; sn_gy = sn_wy - (S).s6 * (S).s4;   \
                      sn_gz = sn_wz - (S).s6 * (S).s5; }                                  \
    else {                                                                                \
        const float sn_ir = sn_r2 > 0.0f ? 1.0f / VV_SQRT1(sn_r2) : 0.0f;                 \
        sn_gx = (S).s9 * (S).s3 + (S).sa * sn_rx * sn_ir;                                 \
        sn_gy = (S).s9 * (S).s4 + (S).sa * sn_ry * sn_ir;                                 \
        sn_gz = (S).s9 * (S).s5 + (S).sa * sn_rz * sn_ir;                                 \
    }                                                                                     \
    const float sn_n2 = sn_gx * sn_gx + sn_gy * sn_gy + sn_gz * sn_gz;                    \
    const float sn_in = sn_n2 > 0.0f ? 1.0f / VV_SQRT1(sn_n2) : 0.0f;                     \
    NX = sn_gx * sn_in; NY = sn_gy * sn_in; NZ = sn_gz * sn_in;                           \
} while (0)

/* Camera: cam[0..2] N0, [3..5] NX, [6..8] NY, [9..11] D0, [12..14] DX, [15..17] DY,
 * [18..21] row 2 of the local view-projection matrix, [22..25] row 3,
 * [26] FP0, [27] FP1 (pixel footprint FP0 + FP1 t), [28] t_far (clipping along the ray). */
#define CAMERA_RAY(I, J, OX, OY, OZ, DX_, DY_, DZ_) do {                                  \
    const float cr_x = 2.0f * ((float)(I) + 0.5f) * iw - 1.0f;                            \
    const float cr_y = 2.0f * ((float)(J) + 0.5f) * ih - 1.0f;                            \
    VV_CAMERA_RAY(float, VV_SQRT1, cam, cr_x, cr_y, cr_ox, cr_oy, cr_oz, cr_dx, cr_dy, cr_dz) \
    OX = cr_ox; OY = cr_oy; OZ = cr_oz; DX_ = cr_dx; DY_ = cr_dy; DZ_ = cr_dz;            \
} while (0)

/* One slab of the ray-box test: clip [T0, T1] by O + t D in [0, B] along one axis. */
#define RAY_SLAB(O, D_, B, T0, T1) do {                                                  \
    float rb_a = D_ != 0.0f ? 1.0f / D_ : VV_BIG;                                         \
    float rb_lo = (0.0f - O) * rb_a, rb_hi = (B - O) * rb_a, rb_b;                        \
    if (D_ == 0.0f) { rb_lo = (O >= 0.0f && O <= B) ? -VV_BIG : VV_BIG;                   \
                      rb_hi = -rb_lo; }                                                   \
    rb_b = VV_MIN(rb_lo, rb_hi); rb_hi = VV_MAX(rb_lo, rb_hi);                            \
    T0 = VV_MAX(T0, rb_b); T1 = VV_MIN(T1, rb_hi);                                        \
} while (0)

/* Ray entry/exit of the box [0, BX] x [0, BY] x [0, BZ]. */
#define RAY_BOX(OX, OY, OZ, DX_, DY_, DZ_, T0, T1) do {                                   \
    T0 = 0.0f; T1 = VV_BIG;                                                               \
    RAY_SLAB(OX, DX_, bx, T0, T1);                                                        \
    RAY_SLAB(OY, DY_, by, T0, T1);                                                        \
    RAY_SLAB(OZ, DZ_, bz, T0, T1);                                                        \
} while (0)

/* Newton steps on the exact union distance along the ray (t <- t + U / cos, the cosine
 * from the nearest segment's analytic normal, clamped at 0.05): from a point within eps of the
 * surface, t TN converges to the hit; U, B receive the final distance and record. */
#ifndef VV_NREF
#define VV_NREF 4
#endif
#define REFINE(TN, U, B) do {                                                             \
    for (int rf_it = 0; rf_it < VV_NREF; ++rf_it) {                                       \
        const float rf_x = ox + TN * dx, rf_y = oy + TN * dy, rf_z = oz + TN * dz;        \
        REFINE_LIST(rf_x, rf_y, rf_z, U, B);                                              \
        if (B < 0) { U = VV_BIG; break; }                                                 \
        const float16 rf_S = segs[B];                                                     \
        float rf_gx, rf_gy, rf_gz;                                                        \
        SC_NORMAL(rf_S, rf_x, rf_y, rf_z, rf_gx, rf_gy, rf_gz);                           \
        float rf_c = -(rf_gx * dx + rf_gy * dy + rf_gz * dz);                             \
        rf_c = rf_c < 0.05f ? 0.05f : rf_c;                                               \
        const float rf_s = U / rf_c;                                                      \
        if (rf_s < 1e-3f * eps && rf_s > -1e-3f * eps) break;                             \
        TN += rf_s;                                                                   \
    }                                                                                     \
} while (0)

#define TRACE_ARGS                                                                        \
    __global const float* sdf, __global const int* vseg,                                  \
    __global const float16* segs, __global const uint* offsets,                           \
    __global const int* lists, __global const uint* foffsets,                             \
    __global const int2* flists, const int nfx, const int nfy, const int nfz,             \
    const float TF, __global const float* fbound,                                         \
    const int nx, const int ny, const int nz, const int ncx, const int ncy, const int ncz, \
    const float hx, const float hy, const float hz, const float T,                        \
    const float HYB, const float EPSR, const int max_steps, const int hybrid,             \
    const int w, const int h, __constant float* cam,                                      \
    __global float* o_depth, __global float* o_t, __global float* o_pos,                  \
    __global float* o_nrm, __global int* o_seg,                                           \
    __global float* o_dmin, __global float* o_tmin,                                       \
    __global float* o_cmin, __global float* o_ctmin, __global int* o_steps

/* The scalar march of one ray from t (state: t t1 dmin tmin cmin ctmin prev tprev steps;
 * sets hit, bk; ray ox..dz in scope). Used by trace_pixel and to finish tile lanes. */
#define MARCH() do {                                                                        \
    while (t <= t1 && steps < max_steps) {                                                  \
        ++steps;                                                                            \
        const float px = ox + t * dx, py = oy + t * dy, pz = oz + t * dz;                   \
        float s;                                                                            \
        TRILINEAR(px, py, pz, s);                                                           \
        const float eps = EPSR * (cam[26] + cam[27] * t);                                   \
        float step;                                                                         \
        int exact = 1;                                                                      \
        if (!hybrid) {                                                                      \
            step = s;                                                                       \
            if (s < eps) { hit = 1; break; }                                                \
        } else if (s > HYB) {                                                               \
            step = s - hdiag;                                                               \
            exact = 0;                                                                      \
        } else {                                                                            \
            int ci; float r2, U; int b;                                                     \
            CELL_OF(px, py, pz, ci, r2);                                                    \
            LIST_MIN(ci, px, py, pz, U, b);                                                 \
            if (U < eps) {                                                                  \
                float tn = t;                                                               \
                REFINE(tn, U, b);                                                           \
                if (U < 0.1f * eps && U > -0.1f * eps) { hit = 1; bk = b; t = tn; break; }  \
            }                                                                               \
            const float L = VV_MIN(U, T - VV_SQRT1(r2));                                    \
            step = VV_MAX(L, s - hdiag);                                                    \
        }                                                                                   \
        if (step < dmin) { dmin = step; tmin = t; }                                         \
        if ((step > prev || !exact) && prev < cmin) { cmin = prev; ctmin = tprev; }         \
        prev = exact ? step : VV_BIG; tprev = t;                                            \
        t += VV_MAX(step, eps);                                                             \
    }                                                                                       \
} while (0)

/* The first hit of a ray over the bin's segments: a nearer t, or a t within float32
 * rounding of the best (4e-6 of it, a few ulps) and a lower edge id, so that coincident
 * surfaces (two edges' records meeting on one node sphere, a zero-length edge on its
 * parent's end) take one label instead of salt and pepper. */
#define VV_FIRST(t, th, e, B)                                                              \
    (((t) < (th) * (1.0f - 4e-6f)) |                 /* t >= 0: ray parameters */         \
     (((t) <= (th) * (1.0f + 4e-6f)) & ((int16)(e) < (B))))

/* Normal, segment, depth and the writes of one pixel after the march (W1 / W3: the stores,
 * to the global buffers at pix in trace_pixel, to the tile's private rows in trace_tile). */
#define FINISH() do {                                                                     \
    float nxo = 0.0f, nyo = 0.0f, nzo = 0.0f, depth = 1.0f;                               \
    int sego = -1;                                                                        \
    if (hit) {                                                                            \
        const float px = ox + t * dx, py = oy + t * dy, pz = oz + t * dz;                 \
        if (bk < 0) {  /* trilinear-only: segment of the nearest voxel */                 \
            int vi = (int)(px * ihx + 0.5f), vj = (int)(py * ihy + 0.5f);                 \
            int vk = (int)(pz * ihz + 0.5f);                                              \
            vi = vi < 0 ? 0 : (vi >= nx ? nx - 1 : vi);                                   \
            vj = vj < 0 ? 0 : (vj >= ny ? ny - 1 : vj);                                   \
            vk = vk < 0 ? 0 : (vk >= nz ? nz - 1 : vk);                                   \
            sego = vseg[vi + nx * (vj + ny * vk)];                                        \
            /* central differences of the trilinear volume */                             \
            float a, b2, g2;                                                              \
            const float e = 0.25f * hx;                                                   \
            TRILINEAR(px + e, py, pz, a); TRILINEAR(px - e, py, pz, b2); nxo = a - b2;    \
            TRILINEAR(px, py + e, pz, a); TRILINEAR(px, py - e, pz, b2); nyo = a - b2;    \
            TRILINEAR(px, py, pz + e, a); TRILINEAR(px, py, pz - e, b2); nzo = a - b2;    \
            g2 = nxo * nxo + nyo * nyo + nzo * nzo;                                       \
            g2 = g2 > 0.0f ? 1.0f / VV_SQRT1(g2) : 0.0f;                                  \
            nxo *= g2; nyo *= g2; nzo *= g2;                                              \
        } else {                                                                          \
            const float16 S = segs[bk];                                                   \
            sego = as_int(S.sf);                                                          \
            SC_NORMAL(S, px, py, pz, nxo, nyo, nzo);                                      \
        }                                                                                 \
        const float zc = cam[18] * px + cam[19] * py + cam[20] * pz + cam[21];            \
        const float wc = cam[22] * px + cam[23] * py + cam[24] * pz + cam[25];            \
        depth = 0.5f * zc / wc + 0.5f;                                                    \
        W3(o_pos, px, py, pz);                                                            \
    } else {                                                                              \
        W3(o_pos, 0.0f, 0.0f, 0.0f);                                                      \
        t = VV_BIG;                                                                       \
    }                                                                                     \
    W1(o_depth, depth); W1(o_t, t); W3(o_nrm, nxo, nyo, nzo); W1(o_seg, sego);            \
    W1(o_dmin, dmin); W1(o_tmin, tmin); W1(o_cmin, cmin); W1(o_ctmin, ctmin);             \
    W1(o_steps, steps);                                                                   \
} while (0)

/* One pixel per work-item: the simple, readable version of the kernel. */
#define W1(A, V) A[pix] = (V)
#define W3(A, X, Y, Z) do { A[3 * pix] = (X); A[3 * pix + 1] = (Y); A[3 * pix + 2] = (Z); } while (0)
__kernel void trace_pixel(TRACE_ARGS)
{
    const int i = get_global_id(0), j = get_global_id(1);
    if (i >= w || j >= h) return;
    const int pix = i + w * j;
    const float iw = 1.0f / (float)w, ih = 1.0f / (float)h;
    const float ihx = 1.0f / hx, ihy = 1.0f / hy, ihz = 1.0f / hz;
    const float mx = (float)(nx - 1), my = (float)(ny - 1), mz = (float)(nz - 1);
    const float bx = mx * hx, by = my * hy, bz = mz * hz;
    const float hdiag = 0.5f * VV_SQRT1(hx * hx + hy * hy + hz * hz);
    float ox, oy, oz, dx, dy, dz;
    CAMERA_RAY(i, j, ox, oy, oz, dx, dy, dz);
    float t0, t1;
    RAY_BOX(ox, oy, oz, dx, dy, dz, t0, t1);
    t1 = VV_MIN(t1, cam[28]);
    float t = t0;
    float dmin = VV_BIG, tmin = VV_BIG, cmin = VV_BIG, ctmin = VV_BIG;
    float prev = VV_BIG, tprev = 0.0f;
    int hit = 0, bk = -1, steps = 0;
    MARCH();
    FINISH();
}

#undef W1
#undef W3

/* ---- 4x4 pixel tiles as the 16 lanes of float16 vectors ------------------------------ */
#ifdef VV_TRACE_STATS
#define VV_STAT(X) X
#else
#define VV_STAT(X)
#endif
#define ANY16(M, OUT) do {                                                                \
    const int8 a8_ = (M).lo | (M).hi; const int4 a4_ = a8_.lo | a8_.hi;                   \
    const int2 a2_ = a4_.lo | a4_.hi; OUT = (a2_.x | a2_.y) != 0;                         \
} while (0)
#define MIN16I(V, OUT) do {                                                               \
    const int8 m8_ = (V).lo < (V).hi ? (V).lo : (V).hi;                                   \
    const int4 m4_ = m8_.lo < m8_.hi ? m8_.lo : m8_.hi;                                   \
    const int2 m2_ = m4_.lo < m4_.hi ? m4_.lo : m4_.hi;                                   \
    OUT = m2_.x < m2_.y ? m2_.x : m2_.y;                                                  \
} while (0)
/* Inside a loop over the cells of the lanes still PENDING: leave the loop when there are
 * none, else C = the lowest such cell index (of an NX x NY x . grid) and CX CY CZ its
 * coordinates. */
#define NEXT_CELL(PENDING, CELL, NX, NY, C, CX, CY, CZ)                                  \
    int nc_any_;                                                                          \
    ANY16(PENDING, nc_any_);                                                              \
    if (!nc_any_) break;                                                                  \
    int C;                                                                                \
    { const int16 nc_m_ = (PENDING) ? (CELL) : (int16)(0x7fffffff); MIN16I(nc_m_, C); }   \
    const int CZ = C / ((NX) * (NY)), nc_r_ = C - CZ * (NX) * (NY);                       \
    const int CY = nc_r_ / (NX), CX = nc_r_ - CY * (NX)
#define GATHER16(A, I, OFF) ((float16)(A[(I).s0 + (OFF)], A[(I).s1 + (OFF)],              \
    A[(I).s2 + (OFF)], A[(I).s3 + (OFF)], A[(I).s4 + (OFF)], A[(I).s5 + (OFF)],           \
    A[(I).s6 + (OFF)], A[(I).s7 + (OFF)], A[(I).s8 + (OFF)], A[(I).s9 + (OFF)],           \
    A[(I).sa + (OFF)], A[(I).sb + (OFF)], A[(I).sc + (OFF)], A[(I).sd + (OFF)],           \
    A[(I).se + (OFF)], A[(I).sf + (OFF)]))

/* Tile version: the 16 rays of a 4x4 pixel tile march in lock-step (Hart's iteration on
 * float16 lanes). Lanes near the surface evaluate cell lists: one list at a time, chosen as
 * the lowest cell index among the lanes still waiting, evaluated for all 16 lanes at once
 * (any cell's list gives every lane a valid bound min(U, T - |p - c|)), until every near
 * lane has seen its own cell. A lane whose exact distance drops below eps stops; after the
 * loop each stopped lane is refined (Newton, scalar) and, on a near miss, finishes its
 * march with the scalar code of trace_pixel. */
/* With -DVV_CULL: per-tile ray start from tile_cull (trace_grid.cl): a tile's rays start at
 * tile_t[tile] (no inflated segment sphere is met before it) and a tile left at VV_BIG meets
 * none, so its rays do not march at all. */
#if defined(VV_CAST)
#define CULL_ARGS , __global const uint* bin_offsets, __global const int* bins
#elif defined(VV_CULL)
#define CULL_ARGS , __global const float* tile_t
#else
#define CULL_ARGS
#endif

__kernel void trace_tile(TRACE_ARGS CULL_ARGS)
{
    const int gx = get_global_id(0), gy = get_global_id(1);
    const int i0 = 4 * gx, j0 = 4 * gy;
    if (i0 >= w || j0 >= h) return;
#ifdef VV_CAST
    /* an empty bin: no segment (band included) comes near the tile's rays, which all miss;
     * the background's values are written without setting the rays up (most tiles of a
     * whole-tree view: an empty view took 23 ms at 512^2 before) */
    {
        const int tile = gx + ((w + 3) >> 2) * gy;
        if (bin_offsets[tile + 1] == bin_offsets[tile]) {
#ifndef VV_SCALAR_STORE
            if ((w & 3) == 0 && j0 + 3 < h) {  /* whole 4 x 4 tile: 16-byte row stores */
                const float4 one = (float4)(1.0f), big = (float4)(VV_BIG), zero = (float4)(0.0f);
                for (int r = 0; r < 4; ++r) {
                    const int p0 = i0 + w * (j0 + r);
                    *(__global float4*)(o_depth + p0) = one;
                    *(__global float4*)(o_t + p0) = big;
                    *(__global int4*)(o_seg + p0) = (int4)(-1);
                    *(__global float4*)(o_dmin + p0) = big;
                    *(__global float4*)(o_tmin + p0) = big;
                    *(__global float4*)(o_cmin + p0) = big;
                    *(__global float4*)(o_ctmin + p0) = big;
                    *(__global int4*)(o_steps + p0) = (int4)(0);
                    for (int q = 0; q < 3; ++q) {
                        *(__global float4*)(o_pos + 3 * p0 + 4 * q) = zero;
                        *(__global float4*)(o_nrm + 3 * p0 + 4 * q) = zero;
                    }
                }
                return;
            }
#endif
            const int rows = j0 + 4 <= h ? 4 : h - j0, cols = i0 + 4 <= w ? 4 : w - i0;
            for (int r = 0; r < rows; ++r) {
                for (int c = 0; c < cols; ++c) {
                    const int p = i0 + c + w * (j0 + r);
                    o_depth[p] = 1.0f; o_t[p] = VV_BIG; o_seg[p] = -1;
                    o_dmin[p] = VV_BIG; o_tmin[p] = VV_BIG; o_cmin[p] = VV_BIG;
                    o_ctmin[p] = VV_BIG; o_steps[p] = 0;
                    for (int q = 0; q < 3; ++q) { o_pos[3 * p + q] = 0.0f; o_nrm[3 * p + q] = 0.0f; }
                }
            }
            return;
        }
    }
#endif
    const float iw = 1.0f / (float)w, ih = 1.0f / (float)h;
    const float ihx = 1.0f / hx, ihy = 1.0f / hy, ihz = 1.0f / hz;
    const float mx = (float)(nx - 1), my = (float)(ny - 1), mz = (float)(nz - 1);
    const float bx = mx * hx, by = my * hy, bz = mz * hz;
    const float hdiag = 0.5f * VV_SQRT1(hx * hx + hy * hy + hz * hz);
    const float16 LI = (float16)(0.f, 1.f, 2.f, 3.f, 0.f, 1.f, 2.f, 3.f,
                                 0.f, 1.f, 2.f, 3.f, 0.f, 1.f, 2.f, 3.f);
    const float16 LJ = (float16)(0.f, 0.f, 0.f, 0.f, 1.f, 1.f, 1.f, 1.f,
                                 2.f, 2.f, 2.f, 2.f, 3.f, 3.f, 3.f, 3.f);
    const float16 X = 2.0f * (LI + ((float)i0 + 0.5f)) * iw - 1.0f;
    const float16 Y = 2.0f * (LJ + ((float)j0 + 0.5f)) * ih - 1.0f;
    VV_CAMERA_RAY(float16, VV_SQRT16, cam, X, Y, OX, OY, OZ, DX, DY, DZ)
    /* ray-box entry and exit, per lane (directions never exactly 0 after the tiny nudge) */
    float16 T0 = (float16)(0.0f), T1 = (float16)(VV_BIG);
#define SLAB(O, D, B) {                                                                   \
        const float16 dd_ = (D) != 0.0f ? (D) : (float16)(1e-30f);                         \
        const float16 ia_ = 1.0f / dd_;                                                   \
        const float16 lo_ = (0.0f - (O)) * ia_, hi_ = ((B) - (O)) * ia_;                  \
        const float16 a_ = lo_ < hi_ ? lo_ : hi_, b_ = lo_ < hi_ ? hi_ : lo_;             \
        T0 = a_ > T0 ? a_ : T0; T1 = b_ < T1 ? b_ : T1; }
    SLAB(OX, DX, bx) SLAB(OY, DY, by) SLAB(OZ, DZ, bz)
#undef SLAB
    T1 = T1 < cam[28] ? T1 : (float16)(cam[28]);
#if defined(VV_CULL) && !defined(VV_CAST)
    {
        const float tt = tile_t[gx + ((w + 3) >> 2) * gy];
        T0 = T0 > tt ? T0 : (float16)(tt);
    }
#endif
    const int16 inimg = (VV_CVT_I16(LI) + i0 < w) & (VV_CVT_I16(LJ) + j0 < h);
    int16 active = inimg & (T0 <= T1);
    float16 t = T0;
    float16 dmin = (float16)(VV_BIG), tmin = (float16)(VV_BIG);
    float16 cmin = (float16)(VV_BIG), ctmin = (float16)(VV_BIG);
    float16 prev = (float16)(VV_BIG), tprev = (float16)(0.0f);
    int16 hitv = (int16)(0), bkv = (int16)(-1), stepsv = (int16)(0);
    const float16 EPS0 = (float16)(EPSR * cam[26]), EPS1 = (float16)(EPSR * cam[27]);
    const int sy = nx, sz = nx * ny;
    int st_it = 0, st_near = 0, st_list = 0, st_seg = 0;
    int casted = 0;
#ifdef VV_CAST
    /* Ray casting of the tile's bin (tile_fill, trace_grid.cl): the exact first hit is the
     * least first intersection (SC_RAY) over the bin's segments whose bare bounding sphere
     * covers the tile (every segment a ray of the tile can hit is among them). Then, over the
     * whole bin (band included), each segment's closest approach: the ray point nearest to
     * its axis (clamped to the ray's span before the hit), where its exact distance gives
     * dmin (missed rays: the silhouettes) and, on hit rays, contour_dmin where the segment
     * is nearer than the hit segment there (a local minimum of the union distance before
     * the hit: the inner-contour rule). A tile with more than VV_BIN_MAX segments is sphere
     * traced instead. */
    {
        const int tile = gx + ((w + 3) >> 2) * gy;
        const int nb = (int)(bin_offsets[tile + 1] - bin_offsets[tile]);
        if (nb <= VV_BIN_MAX) {
            __global const int* bin = bins + bin_offsets[tile];
            const int16 live = active;
            float16 th = (float16)(VV_BIG);
            int16 B = (int16)(-1);
            /* the rays' first points (in the box, past the near plane): a ray starting
             * inside a vessel (near plane or box face cutting it) hits at once there */
            const float16 P0X = OX + T0 * DX, P0Y = OY + T0 * DY, P0Z = OZ + T0 * DZ;
            for (int k = 0; k < nb; ++k) {
                const int e = bin[k];
                if (e < 0) continue;  /* band only */
                const float16 S = segs[e];
                const float hs = 0.5f * S.s6;
                const float cx = S.s0 + hs * S.s3, cy = S.s1 + hs * S.s4;
                const float cz = S.s2 + hs * S.s5;
                {
                    const float16 ux = P0X - cx, uy = P0Y - cy, uz = P0Z - cz;
                    const float R0 = hs + S.s7;
                    int anyin;
                    ANY16(live & (ux * ux + uy * uy + uz * uz <= R0 * R0), anyin);
                    if (anyin) {
                        float16 d0;
                        SC_DIST(float16, int16, VV_SQRT16, S, P0X, P0Y, P0Z, d0);
                        const int16 in = live & (d0 < 0.0f) & VV_FIRST(T0, th, e, B);
                        th = in ? T0 : th;
                        B = in ? (int16)(e) : B;
                    }
                }
                /* shift each ray's origin to its point nearest the segment's centre */
                const float16 tc = (cx - OX) * DX + (cy - OY) * DY + (cz - OZ) * DZ;
                const float16 ax = OX + tc * DX - S.s0, ay = OY + tc * DY - S.s1;
                const float16 az = OZ + tc * DZ - S.s2;
                float16 tr;
                SC_RAY(float16, int16, VV_SQRT16, S, ax, ay, az, DX, DY, DZ, T0 - tc, tr);
                const float16 tt = tc + tr;
                const int16 m = live & (tr < VV_BIG) & (tt <= T1) & VV_FIRST(tt, th, e, B);
                th = m ? tt : th;
                B = m ? (int16)(e) : B;
            }
            const int16 hitm = B >= 0;
            const float16 tend = hitm ? th : T1;
            /* the hit segment's fields, per lane (misses: segment 0, masked below) */
            const int16 bi = (hitm ? B : (int16)(0)) * 16;
            __global const float* sf = (__global const float*)segs;
            const float16 F0 = GATHER16(sf, bi, 0), F1 = GATHER16(sf, bi, 1);
            const float16 F2 = GATHER16(sf, bi, 2), F3 = GATHER16(sf, bi, 3);
            const float16 F4 = GATHER16(sf, bi, 4), F5 = GATHER16(sf, bi, 5);
            const float16 F6 = GATHER16(sf, bi, 6), F7 = GATHER16(sf, bi, 7);
            const float16 F8 = GATHER16(sf, bi, 8), F9 = GATHER16(sf, bi, 9);
            const float16 F10 = GATHER16(sf, bi, 10), F11 = GATHER16(sf, bi, 11);
            const float16 F12 = GATHER16(sf, bi, 12);
            for (int k = 0; k < nb; ++k) {
                const int e0 = bin[k];
                const int e = e0 < 0 ? ~e0 : e0;
                const float16 S = segs[e];
                const float16 wx = OX - S.s0, wy = OY - S.s1, wz = OZ - S.s2;
                const float16 be = DX * S.s3 + DY * S.s4 + DZ * S.s5;
                const float16 dw = DX * wx + DY * wy + DZ * wz;
                const float16 ew = S.s3 * wx + S.s4 * wy + S.s5 * wz;
                const float16 den = 1.0f - be * be;
                const float16 tl = den > 1e-6f ? (be * ew - dw) / (den > 1e-6f ? den : 1.0f)
                                               : -dw;
                float16 sg = ew + tl * be;
                sg = sg < 0.0f ? (float16)(0.0f) : (sg > S.s6 ? (float16)(S.s6) : sg);
                const float16 tau = sg * be - dw;
                const int16 inner = (tau > T0) & (tau < tend);
                const float16 tq = tau < T0 ? T0 : (tau > tend ? tend : tau);
                const float16 qx = OX + tq * DX, qy = OY + tq * DY, qz = OZ + tq * DZ;
                float16 de;
                SC_DIST(float16, int16, VV_SQRT16, S, qx, qy, qz, de);
                const int16 lm = live & ~hitm & (de < dmin);
                dmin = lm ? de : dmin;
                tmin = lm ? tq : tmin;
                const int16 cand = live & hitm & inner & ((int16)(e) != B) & (de < cmin);
                int anyc;
                ANY16(cand, anyc);
                if (anyc) {
                    float16 dB;
                    SC_DIST_F(float16, int16, VV_SQRT16, F0, F1, F2, F3, F4, F5, F6, F7, F8,
                              F9, F10, F11, F12, qx, qy, qz, dB);
                    const int16 cm = cand & (de < dB);
                    cmin = cm ? de : cmin;
                    ctmin = cm ? tq : ctmin;
                }
            }
            t = hitm ? th : t;
            hitv = hitm;
            bkv = B;
            stepsv = (int16)(nb);
            casted = 1;
        }
    }
#endif
    for (int it = 0; it < max_steps && !casted; ++it) {
        int any;
        ANY16(active, any);
        if (!any) break;
        VV_STAT(st_it += 1);
        stepsv -= active;  /* active lanes are -1 */
        const float16 px = OX + t * DX, py = OY + t * DY, pz = OZ + t * DZ;
#ifdef VV_GRID
        /* far field: the fine cell's lower bound FB of the distance at its centre c'
         * (exact where its list is not empty), FB - |p - c'| (1-Lipschitz); near the
         * surface: the fine cell lists, sorted, each stopped as soon as no later entry can
         * beat the lanes it serves */
        float16 f;
        f = (px * ihx + 0.5f) * FK_I;
        int16 qx = VV_CVT_I16(f); qx = VV_CVT_F16(qx) > f ? qx - 1 : qx;
        f = (py * ihy + 0.5f) * FK_I;
        int16 qy = VV_CVT_I16(f); qy = VV_CVT_F16(qy) > f ? qy - 1 : qy;
        f = (pz * ihz + 0.5f) * FK_I;
        int16 qz = VV_CVT_I16(f); qz = VV_CVT_F16(qz) > f ? qz - 1 : qz;
        qx = qx < 0 ? (int16)(0) : (qx >= nfx ? (int16)(nfx - 1) : qx);
        qy = qy < 0 ? (int16)(0) : (qy >= nfy ? (int16)(nfy - 1) : qy);
        qz = qz < 0 ? (int16)(0) : (qz >= nfz ? (int16)(nfz - 1) : qz);
        const int16 cell = qx + nfx * (qy + nfy * qz);
        float16 rown;
        {
            const float16 ex = px - (FK * VV_CVT_F16(qx) + FK_C) * hx;
            const float16 ey = py - (FK * VV_CVT_F16(qy) + FK_C) * hy;
            const float16 ez = pz - (FK * VV_CVT_F16(qz) + FK_C) * hz;
            rown = VV_SQRT16(ex * ex + ey * ey + ez * ez);
        }
        const float16 lb = GATHER16(fbound, cell, 0) - rown;
        const float16 eps = EPS0 + EPS1 * t;
        float16 step = lb;
        const int16 near = active & (lb <= HYB);
        const int16 exact = near;
        int16 stop = (int16)(0);
        int anynear;
        ANY16(near, anynear);
        VV_STAT(st_near += anynear);
        if (anynear) {
            int16 pending = near;
            float16 U = (float16)(VV_BIG), R = (float16)(-VV_BIG);
            int16 B = (int16)(-1);
            for (int guard = 0; guard < 16; ++guard) {
                NEXT_CELL(pending, cell, nfx, nfy, c, cx_, cy_, cz_);
                const int16 care = pending & (cell == c);
                const float16 ex = px - (FK * cx_ + FK_C) * hx;
                const float16 ey = py - (FK * cy_ + FK_C) * hy;
                const float16 ez = pz - (FK * cz_ + FK_C) * hz;
                const float16 rc = VV_SQRT16(ex * ex + ey * ey + ez * ez);
                const uint kb = foffsets[c + 1];
                float dstop = TF;
                VV_STAT(st_list += 1);
                for (uint k = foffsets[c]; k < kb; ++k) {
                    const int2 e = flists[k];
                    const float dk = as_float(e.y);
                    const int16 need = care & (dk - rc < U);
                    int anyneed;
                    ANY16(need, anyneed);
                    if (!anyneed) { dstop = dk; break; }
                    VV_STAT(st_seg += 1);
                    const float16 S = segs[e.x];
                    float16 dd;
                    SC_DIST(float16, int16, VV_SQRT16, S, px, py, pz, dd);
                    const int16 m = dd < U;
                    U = m ? dd : U;
                    B = m ? (int16)(e.x) : B;
                }
                const float16 Rc = dstop - rc;
                R = Rc > R ? Rc : R;
                /* done: the lanes of this cell, and the lanes whose bound is already exact
                 * (U <= R: no unseen segment is closer) or already a far step (>= HYB) */
                pending = pending & ~care & ~(U <= R) & ~((U < R ? U : R) >= HYB);
            }
            const float16 L = U < R ? U : R;
            step = active ? (L > step ? L : step) : step;
            stop = near & (U < eps);
            bkv = stop ? B : bkv;
        }
#else
        /* trilinear sample */
        float16 u = px * ihx, v = py * ihy, ww = pz * ihz;
        u = u < 0.0f ? 0.0f : (u > mx ? (float16)(mx) : u);
        v = v < 0.0f ? 0.0f : (v > my ? (float16)(my) : v);
        ww = ww < 0.0f ? 0.0f : (ww > mz ? (float16)(mz) : ww);
        int16 ii = VV_CVT_I16(u), jj = VV_CVT_I16(v), kk = VV_CVT_I16(ww);
        ii = ii > nx - 2 ? (int16)(nx - 2) : ii;
        jj = jj > ny - 2 ? (int16)(ny - 2) : jj;
        kk = kk > nz - 2 ? (int16)(nz - 2) : kk;
        const float16 fx = u - VV_CVT_F16(ii), fy = v - VV_CVT_F16(jj);
        const float16 fz = ww - VV_CVT_F16(kk);
        const int16 base = ii + nx * (jj + ny * kk);
        const float16 v000 = GATHER16(sdf, base, 0), v100 = GATHER16(sdf, base, 1);
        const float16 v010 = GATHER16(sdf, base, sy), v110 = GATHER16(sdf, base, sy + 1);
        const float16 v001 = GATHER16(sdf, base, sz), v101 = GATHER16(sdf, base, sz + 1);
        const float16 v011 = GATHER16(sdf, base, sz + sy);
        const float16 v111 = GATHER16(sdf, base, sz + sy + 1);
        const float16 c00 = v000 + fx * (v100 - v000), c10 = v010 + fx * (v110 - v010);
        const float16 c01 = v001 + fx * (v101 - v001), c11 = v011 + fx * (v111 - v011);
        const float16 c0 = c00 + fy * (c10 - c00), c1 = c01 + fy * (c11 - c01);
        const float16 s = c0 + fz * (c1 - c0);
        const float16 eps = EPS0 + EPS1 * t;
        float16 step;
        int16 exact, stop;
        if (!hybrid) {
            step = s;
            exact = active;
            stop = active & (s < eps);
        } else {
            step = s - hdiag;
            const int16 near = active & (s <= HYB);
            exact = near;
            stop = (int16)(0);
            int anynear;
            ANY16(near, anynear);
            VV_STAT(st_near += anynear);
            if (anynear) {
                /* own cell of every lane */
                float16 f;
                f = (px * ihx + 0.5f) * 0.25f;
                int16 qx = VV_CVT_I16(f); qx = VV_CVT_F16(qx) > f ? qx - 1 : qx;
                f = (py * ihy + 0.5f) * 0.25f;
                int16 qy = VV_CVT_I16(f); qy = VV_CVT_F16(qy) > f ? qy - 1 : qy;
                f = (pz * ihz + 0.5f) * 0.25f;
                int16 qz = VV_CVT_I16(f); qz = VV_CVT_F16(qz) > f ? qz - 1 : qz;
                qx = qx < 0 ? (int16)(0) : (qx >= ncx ? (int16)(ncx - 1) : qx);
                qy = qy < 0 ? (int16)(0) : (qy >= ncy ? (int16)(ncy - 1) : qy);
                qz = qz < 0 ? (int16)(0) : (qz >= ncz ? (int16)(ncz - 1) : qz);
                const int16 cell = qx + ncx * (qy + ncy * qz);
                int16 pending = near;
                float16 U = (float16)(VV_BIG), R = (float16)(-VV_BIG);
                int16 B = (int16)(-1);
                for (int guard = 0; guard < 16; ++guard) {
                    NEXT_CELL(pending, cell, ncx, ncy, c, cx_, cy_, cz_);
                    const float16 ex = px - (4.0f * cx_ + 1.5f) * hx;
                    const float16 ey = py - (4.0f * cy_ + 1.5f) * hy;
                    const float16 ez = pz - (4.0f * cz_ + 1.5f) * hz;
                    const float16 Rc = T - VV_SQRT16(ex * ex + ey * ey + ez * ez);
                    R = Rc > R ? Rc : R;
                    const uint kb = offsets[c + 1];
                    VV_STAT(st_list += 1; st_seg += kb - offsets[c]);
                    for (uint k = offsets[c]; k < kb; ++k) {
                        const int r = lists[k];
                        const float16 S = segs[r];
                        float16 dd;
                        SC_DIST(float16, int16, VV_SQRT16, S, px, py, pz, dd);
                        const int16 m = dd < U;
                        U = m ? dd : U;
                        B = m ? (int16)(r) : B;
                    }
                    pending = pending & (cell != c);
                }
                const float16 L = U < R ? U : R;
                step = near ? (L > step ? L : step) : step;
                stop = near & (U < eps);
                bkv = stop ? B : bkv;
            }
        }
#endif
        const int16 go = active & ~stop;
        /* silhouettes and the contour rule on the lanes that keep going */
        const int16 lower = go & (step < dmin);
        dmin = lower ? step : dmin;
        tmin = lower ? t : tmin;
        const int16 cup = go & ((step > prev) | ~exact) & (prev < cmin);
        cmin = cup ? prev : cmin;
        ctmin = cup ? tprev : ctmin;
        prev = go ? (exact ? step : (float16)(VV_BIG)) : prev;
        tprev = go ? t : tprev;
        hitv |= stop;
        const float16 adv = step > eps ? step : eps;
        t = go ? t + adv : t;
        active = go & (t <= T1);
    }
    /* per lane: refine stopped lanes, finish near misses with the scalar march, write */
    float at[16], at1[16], adm[16], atm[16], acm[16], actm[16], apv[16], atp[16];
    int ahit[16], abk[16], ast[16], ain[16];
    *(float16*)at = t; *(float16*)at1 = T1; *(float16*)adm = dmin; *(float16*)atm = tmin;
    *(float16*)acm = cmin; *(float16*)actm = ctmin; *(float16*)apv = prev;
    *(float16*)atp = tprev;
    *(int16*)ahit = hitv; *(int16*)abk = bkv; *(int16*)ast = stepsv; *(int16*)ain = inimg;
    /* the tile's outputs, written below as full rows (float4 stores) */
    float b_o_depth[16], b_o_t[16], b_o_dmin[16], b_o_tmin[16], b_o_cmin[16], b_o_ctmin[16];
    float b_o_pos[48], b_o_nrm[48];
    int b_o_seg[16], b_o_steps[16];
#define W1(A, V) b_##A[l] = (V)
#define W3(A, X, Y, Z) do { b_##A[3 * l] = (X); b_##A[3 * l + 1] = (Y);                  \
                            b_##A[3 * l + 2] = (Z); } while (0)
    for (int l = 0; l < 16; ++l) {
        if (!ain[l]) continue;
        const int i = i0 + (l & 3), j = j0 + (l >> 2);
        float ox = 0.0f, oy = 0.0f, oz = 0.0f, dx = 0.0f, dy = 0.0f, dz = 0.0f;
        float t = at[l], t1 = at1[l];
        float dmin = adm[l], tmin = atm[l], cmin = acm[l], ctmin = actm[l];
        float prev = apv[l], tprev = atp[l];
        int hit = ahit[l] != 0, bk = abk[l], steps = ast[l];
        if (hit) {
            CAMERA_RAY(i, j, ox, oy, oz, dx, dy, dz);
            if (hybrid && !casted) {
                const float eps = EPSR * (cam[26] + cam[27] * t);
                float tn = t, U; int b;
                REFINE(tn, U, b);
                if (U < 0.1f * eps && U > -0.1f * eps) { bk = b; t = tn; }
                else {
                    hit = 0; bk = -1;
                    t += eps;
                    MARCH();
                }
            }
        }
        FINISH();
    }
#undef W1
#undef W3
#ifdef VV_TRACE_STATS
    b_o_ctmin[0] = (float)st_it; b_o_ctmin[1] = (float)st_near;
    b_o_ctmin[2] = (float)st_list; b_o_ctmin[3] = (float)st_seg;
#endif
#ifndef VV_SCALAR_STORE
    if ((w & 3) == 0 && j0 + 3 < h) {  /* i0 + 3 < w too; rows 16-byte aligned */
        for (int r = 0; r < 4; ++r) {
            const int p0 = i0 + w * (j0 + r);
            *(__global float4*)(o_depth + p0) = *(float4*)(b_o_depth + 4 * r);
            *(__global float4*)(o_t + p0) = *(float4*)(b_o_t + 4 * r);
            *(__global int4*)(o_seg + p0) = *(int4*)(b_o_seg + 4 * r);
            *(__global float4*)(o_dmin + p0) = *(float4*)(b_o_dmin + 4 * r);
            *(__global float4*)(o_tmin + p0) = *(float4*)(b_o_tmin + 4 * r);
            *(__global float4*)(o_cmin + p0) = *(float4*)(b_o_cmin + 4 * r);
            *(__global float4*)(o_ctmin + p0) = *(float4*)(b_o_ctmin + 4 * r);
            *(__global int4*)(o_steps + p0) = *(int4*)(b_o_steps + 4 * r);
            for (int q = 0; q < 3; ++q) {
                *(__global float4*)(o_pos + 3 * p0 + 4 * q) = *(float4*)(b_o_pos + 12 * r + 4 * q);
                *(__global float4*)(o_nrm + 3 * p0 + 4 * q) = *(float4*)(b_o_nrm + 12 * r + 4 * q);
            }
        }
    } else
#endif
    {
        for (int l = 0; l < 16; ++l) {
            if (!ain[l]) continue;
            const int p = i0 + (l & 3) + w * (j0 + (l >> 2));
            o_depth[p] = b_o_depth[l]; o_t[p] = b_o_t[l]; o_seg[p] = b_o_seg[l];
            o_dmin[p] = b_o_dmin[l]; o_tmin[p] = b_o_tmin[l]; o_cmin[p] = b_o_cmin[l];
            o_ctmin[p] = b_o_ctmin[l]; o_steps[p] = b_o_steps[l];
            for (int q = 0; q < 3; ++q) {
                o_pos[3 * p + q] = b_o_pos[3 * l + q]; o_nrm[3 * p + q] = b_o_nrm[3 * l + q];
            }
        }
    }
}
