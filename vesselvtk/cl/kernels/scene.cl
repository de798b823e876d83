/* scene.cl -- sphere tracing of a composite scene (vesselvtk.scene.Scene): the vessel tree
 * exact, other parts from distance volumes on the vessel SDF's grid (seed section 5, "SDF
 * features", Fig. 11; shared/reference/algorithms.md section 11):
 *
 *   F(p) = min( vessels(p), max(organ(p), -carve(p)), part_1(p), ... )
 *
 * vessels(p): the exact sphere-cone distance over the segment list of p's nearest cell
 *   (sphere_cone.h), min(U, G - |p - c|) with the SkeletonSDF's far-field bound G, and
 *   at most T - |p - c| when the list cannot certify it; every value a lower bound of
 *   the true distance and exact near the vessels, so thin vessels are never skipped.
 * organ, carve, parts: trilinear samples of float32 volumes on the same grid. max(a, -b)
 *   carves b out of a; its zero set is closed (a cut "always produces a valid surface").
 * The label of a hit is the part attaining the minimum: the vessel edge id (>= 0), or
 *   -2 for the organ's surface, -3 for the cut face (the carve surface inside the organ),
 *   -4 - k for part k; -1 is the background, as in vv.trace.
 *
 * One work-item per pixel; rays (local coordinates, unit directions) and their interval
 * inside the grid box come from the host. A hit is F < eps; the normal is the central
 * difference gradient of F.
 */
#include "sphere_cone.h"

#define SC_CELL_IDX(cx, cy, cz) ((cx) + ncx * ((cy) + ncy * (cz)))

/* trilinear sample of volume V (nx, ny, nz) at local (PX, PY, PZ) (clamped to the box) */
#define TRILIN(V, PX, PY, PZ, OUT) do {                                               \
    float tx_ = (PX) / hx, ty_ = (PY) / hy, tz_ = (PZ) / hz;                          \
    tx_ = tx_ < 0.0f ? 0.0f : (tx_ > nx - 1.0f ? nx - 1.0f : tx_);                    \
    ty_ = ty_ < 0.0f ? 0.0f : (ty_ > ny - 1.0f ? ny - 1.0f : ty_);                    \
    tz_ = tz_ < 0.0f ? 0.0f : (tz_ > nz - 1.0f ? nz - 1.0f : tz_);                    \
    int ix_ = (int)tx_, iy_ = (int)ty_, iz_ = (int)tz_;                               \
    ix_ = ix_ > nx - 2 ? nx - 2 : ix_; iy_ = iy_ > ny - 2 ? ny - 2 : iy_;             \
    iz_ = iz_ > nz - 2 ? nz - 2 : iz_;                                                \
    ix_ = ix_ < 0 ? 0 : ix_; iy_ = iy_ < 0 ? 0 : iy_; iz_ = iz_ < 0 ? 0 : iz_;        \
    const float fx_ = tx_ - ix_, fy_ = ty_ - iy_, fz_ = tz_ - iz_;                    \
    const int sx_ = nx > 1 ? 1 : 0, sy_ = ny > 1 ? nx : 0, sz_ = nz > 1 ? nx * ny : 0; \
    __global const float* b_ = (V) + ix_ + nx * (iy_ + ny * iz_);                     \
    const float c00_ = b_[0] + fx_ * (b_[sx_] - b_[0]);                               \
    const float c10_ = b_[sy_] + fx_ * (b_[sy_ + sx_] - b_[sy_]);                     \
    const float c01_ = b_[sz_] + fx_ * (b_[sz_ + sx_] - b_[sz_]);                     \
    const float c11_ = b_[sz_ + sy_] + fx_ * (b_[sz_ + sy_ + sx_] - b_[sz_ + sy_]);   \
    const float c0_ = c00_ + fy_ * (c10_ - c00_), c1_ = c01_ + fy_ * (c11_ - c01_);   \
    OUT = c0_ + fz_ * (c1_ - c0_);                                                    \
} while (0)

/* the vessels' distance at local point p (a lower bound, exact near them) and its edge;
 * -DVV_SOLIDS_ONLY leaves them out (render.trace.CompositeTracer traces the vessels with
 * the fast Tracer and the solids here, and takes the nearer hit: the first hit of a union) */
#ifdef VV_SOLIDS_ONLY
#define VESSEL_FIELD(PX, PY, PZ, F, LAB) do { F = VV_BIG; LAB = -1; } while (0)
#else
#define VESSEL_FIELD(PX, PY, PZ, F, LAB) do {                                         \
    float fl_ = (PX) / hx; fl_ = (fl_ - 1.5f) * 0.25f + 0.5f;                        \
    int cx_ = (int)VV_FLOOR1(fl_);                                                    \
    fl_ = ((PY) / hy - 1.5f) * 0.25f + 0.5f; int cy_ = (int)VV_FLOOR1(fl_);           \
    fl_ = ((PZ) / hz - 1.5f) * 0.25f + 0.5f; int cz_ = (int)VV_FLOOR1(fl_);           \
    cx_ = cx_ < 0 ? 0 : (cx_ >= ncx ? ncx - 1 : cx_);                                 \
    cy_ = cy_ < 0 ? 0 : (cy_ >= ncy ? ncy - 1 : cy_);                                 \
    cz_ = cz_ < 0 ? 0 : (cz_ >= ncz ? ncz - 1 : cz_);                                 \
    const int c_ = SC_CELL_IDX(cx_, cy_, cz_);                                        \
    const float ddx_ = (PX) - (4.0f * cx_ + 1.5f) * hx;                               \
    const float ddy_ = (PY) - (4.0f * cy_ + 1.5f) * hy;                               \
    const float ddz_ = (PZ) - (4.0f * cz_ + 1.5f) * hz;                               \
    const float r_ = VV_SQRT1(ddx_ * ddx_ + ddy_ * ddy_ + ddz_ * ddz_);               \
    float best_ = VV_BIG; int bs_ = -1;                                               \
    for (uint k_ = offsets[c_]; k_ < offsets[c_ + 1]; ++k_) {                         \
        const float16 S_ = segs[lists[k_]];                                           \
        float d_;                                                                     \
        SC_DIST(float, int, VV_SQRT1, S_, (PX), (PY), (PZ), d_);                      \
        if (d_ < best_) { best_ = d_; bs_ = as_int(S_.sf); }                          \
    }                                                                                 \
    const float lb_ = cellG[c_] - r_;                                                 \
    const float cap_ = T - r_;                                                        \
    if (best_ > cap_) best_ = best_ < lb_ ? best_ : lb_;                              \
    F = best_; LAB = bs_;                                                             \
} while (0)
#endif

/* the composed field F at local point p and its label */
#define FIELD(PX, PY, PZ, F, LAB) do {                                                \
    VESSEL_FIELD(PX, PY, PZ, F, LAB);                                                 \
    if (has_organ) {                                                                  \
        float o_; TRILIN(vols, (PX), (PY), (PZ), o_);                                 \
        int ol_ = -2;                                                                 \
        if (has_carve) {                                                              \
            float k2_; TRILIN(vols + nvox, (PX), (PY), (PZ), k2_);                    \
            if (-k2_ > o_) { o_ = -k2_; ol_ = -3; }                                   \
        }                                                                             \
        if (o_ < F) { F = o_; LAB = ol_; }                                            \
    }                                                                                 \
    for (int q_ = 0; q_ < nparts; ++q_) {                                             \
        float s_; TRILIN(vols + (size_t)(part0 + q_) * nvox, (PX), (PY), (PZ), s_);   \
        if (s_ < F) { F = s_; LAB = -4 - q_; }                                        \
    }                                                                                 \
} while (0)

/* The march of one ray (local origin ox..oz, unit direction dx..dz, interval [t0, t1]) and
 * the writes of pixel i: t, segment, dmin / dmin_t, contour_dmin / contour_t, steps,
 * position (local) and normal; SCENE_DEPTH(hit, px, py, pz) writes what else a kernel keeps.
 * The march: hit where F < eps, steps of 0.95 F (at least 0.2 eps); the normal the central
 * difference gradient of F (0.05 voxels). Shared by trace_scene and trace_scene_frame. */
#define SCENE_MARCH_WRITE(i) do {                                                     \
    float t = t0, best = VV_BIG, bt = VV_BIG, cbest = VV_BIG, cbt = VV_BIG;           \
    float prev = VV_BIG, prevt = t0;                                                  \
    int hit = -1, n = 0, lab = -1;                                                    \
    float F = VV_BIG;                                                                 \
    if (t0 < t1) {                                                                    \
        for (n = 0; n < max_steps; ++n) {                                             \
            const float px = ox + t * dx, py = oy + t * dy, pz = oz + t * dz;         \
            FIELD(px, py, pz, F, lab);                                                \
            if (F < best) { best = F; bt = t; }                                       \
            if (F > prev && prev < cbest) { cbest = prev; cbt = prevt; }              \
            if (F < eps) { hit = lab; break; }                                        \
            prev = F; prevt = t;                                                      \
            t += F > 0.2f * eps ? 0.95f * F : 0.2f * eps;                             \
            if (t > t1) break;                                                        \
        }                                                                             \
    }                                                                                 \
    tout[i] = hit != -1 ? t : VV_BIG;                                                 \
    segout[i] = hit;                                                                  \
    dmin[i] = best; dmin_t[i] = bt; cdmin[i] = cbest; ct[i] = cbt;                    \
    steps[i] = n;                                                                     \
    float nx_ = 0.0f, ny_ = 0.0f, nz_ = 0.0f;                                         \
    const float px = ox + t * dx, py = oy + t * dy, pz = oz + t * dz;                 \
    if (hit != -1) {                                                                  \
        const float e = 0.05f * hx;                                                   \
        float a, b; int l;                                                            \
        FIELD(px + e, py, pz, a, l); FIELD(px - e, py, pz, b, l); nx_ = a - b;        \
        FIELD(px, py + e, pz, a, l); FIELD(px, py - e, pz, b, l); ny_ = a - b;        \
        FIELD(px, py, pz + e, a, l); FIELD(px, py, pz - e, b, l); nz_ = a - b;        \
        const float len = VV_SQRT1(nx_ * nx_ + ny_ * ny_ + nz_ * nz_);                \
        if (len > 0.0f) { nx_ /= len; ny_ /= len; nz_ /= len; }                       \
    }                                                                                 \
    pos[3 * i] = px; pos[3 * i + 1] = py; pos[3 * i + 2] = pz;                        \
    nrm[3 * i] = nx_; nrm[3 * i + 1] = ny_; nrm[3 * i + 2] = nz_;                     \
    SCENE_DEPTH(hit, px, py, pz);                                                     \
} while (0)

#define SCENE_FIELD_ARGS                                                              \
    __global const float16* segs, __global const uint* offsets,                       \
    __global const int* lists, __global const float* cellG,                           \
    const int nx, const int ny, const int nz,                                         \
    const int ncx, const int ncy, const int ncz,                                      \
    const float hx, const float hy, const float hz, const float T,                    \
    __global const float* vols, const int has_organ,                                  \
    const int has_carve, const int nparts

#define SCENE_OUT_ARGS                                                                \
    __global float* tout, __global float* pos, __global float* nrm,                   \
    __global int* segout, __global float* dmin, __global float* dmin_t,               \
    __global float* cdmin, __global float* ct, __global int* steps

/* Rays from the host: 8 floats a pixel (local origin, unit direction, t0, t1). */
#define SCENE_DEPTH(HIT, PX, PY, PZ) do { } while (0)
__kernel void trace_scene(SCENE_FIELD_ARGS,
                          __global const float* rays, const int npix,
                          const float eps, const int max_steps, SCENE_OUT_ARGS)
{
    const int i = get_global_id(0);
    if (i >= npix) return;
    const size_t nvox = (size_t)nx * ny * nz;
    const int part0 = (has_organ ? 1 : 0) + (has_carve ? 1 : 0);
    __global const float* R = rays + 8 * i;
    const float ox = R[0], oy = R[1], oz = R[2], dx = R[3], dy = R[4], dz = R[5];
    const float t0 = R[6], t1 = R[7];
    SCENE_MARCH_WRITE(i);
}
#undef SCENE_DEPTH

/* The frame's trace (vesselvtk.scene.SceneTracer, FramePipeline's S3 of a Scene): the same
 * march, the rays built on the device from the frame's 32 camera coefficients
 * (vesselvtk.camera.camera_coefficients, as CAMERA_RAY of trace.cl: cam[0..8] near-plane
 * origin and its NDC x, y steps, cam[9..17] direction and its steps), each clipped to the
 * grid box [0, (n - 1) h]; also the z-buffer depth 0.5 z / w + 0.5 of the hit (cam[18..25],
 * rows 2 and 3 of the local view-projection), 1 on misses: the buffers of Tracer. */
#define SCENE_SLAB(O, D_, B, T0, T1) do {                                             \
    const float sa_ = D_ != 0.0f ? 1.0f / D_ : VV_BIG;                               \
    float slo_ = (0.0f - O) * sa_, shi_ = (B - O) * sa_;                              \
    if (D_ == 0.0f) { slo_ = (O >= 0.0f && O <= B) ? -VV_BIG : VV_BIG; shi_ = -slo_; } \
    const float smn_ = slo_ < shi_ ? slo_ : shi_, smx_ = slo_ < shi_ ? shi_ : slo_;   \
    T0 = T0 > smn_ ? T0 : smn_; T1 = T1 < smx_ ? T1 : smx_;                           \
} while (0)
#define SCENE_DEPTH(HIT, PX, PY, PZ) do {                                             \
    const float zc_ = cam[18] * (PX) + cam[19] * (PY) + cam[20] * (PZ) + cam[21];     \
    const float wc_ = cam[22] * (PX) + cam[23] * (PY) + cam[24] * (PZ) + cam[25];     \
    depth[i] = (HIT) != -1 ? 0.5f * zc_ / wc_ + 0.5f : 1.0f;                          \
} while (0)
__kernel void trace_scene_frame(SCENE_FIELD_ARGS, const int w, const int h,
                                __global const float* cam, const float eps,
                                const int max_steps, __global float* depth, SCENE_OUT_ARGS)
{
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= w || y >= h) return;
    const int i = x + w * y;
    const size_t nvox = (size_t)nx * ny * nz;
    const int part0 = (has_organ ? 1 : 0) + (has_carve ? 1 : 0);
    const float X = 2.0f * ((float)x + 0.5f) / (float)w - 1.0f;
    const float Y = 2.0f * ((float)y + 0.5f) / (float)h - 1.0f;
    VV_CAMERA_RAY(float, VV_SQRT1, cam, X, Y, ox, oy, oz, dx, dy, dz)
    float t0 = 0.0f, t1 = VV_BIG;
    SCENE_SLAB(ox, dx, (nx - 1) * hx, t0, t1);
    SCENE_SLAB(oy, dy, (ny - 1) * hy, t0, t1);
    SCENE_SLAB(oz, dz, (nz - 1) * hz, t0, t1);
    t1 = t1 < cam[28] ? t1 : cam[28];
    SCENE_MARCH_WRITE(i);
}
#undef SCENE_DEPTH
