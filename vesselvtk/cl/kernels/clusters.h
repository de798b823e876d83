/* clusters.h -- cluster pruning over sphere-cone segments for 16 points at once (the lanes
 * of a float16), shared by closest.cl (SkeletonSDF.closest_segment) and convolution.cl (the
 * convolution surface's vertex labels).
 *
 * The segments, in a Morton order of their midpoints (vesselvtk.geometry.segment_clusters),
 * form clusters of 16 with a bounding sphere each (centre, radius: of the members' bounding
 * spheres, the hull of a segment's two spheres, grown by the float32 rounding margin); a
 * cluster or a segment is visited only where its sphere comes within a lane's reach. The
 * caller's scope names the arrays: segs (float16 records, sphere_cone.h), spheres and
 * clusters (float4), nclusters, nseg.
 */
#ifndef VV_CLUSTERS_H
#define VV_CLUSTERS_H

#include "sphere_cone.h"

#define ANY16(M, OUT) do { const int8 a8_ = (M).lo | (M).hi; const int4 a4_ = a8_.lo | a8_.hi; \
    const int2 a2_ = a4_.lo | a4_.hi; OUT = a2_.x | a2_.y; } while (0)
#define ALL16(M, OUT) do { const int8 a8_ = (M).lo & (M).hi; const int4 a4_ = a8_.lo & a8_.hi; \
    const int2 a2_ = a4_.lo & a4_.hi; OUT = a2_.x & a2_.y; } while (0)

/* OUT = some lane of (PX, PY, PZ) lies within REACH (>= 0) of the sphere SPH (centre xyz,
 * radius w) */
#define SPHERE_NEAR(SPH, PX, PY, PZ, REACH, OUT) do {                                   \
    const float4 s_ = (SPH);                                                            \
    const float16 sx_ = (PX) - s_.x, sy_ = (PY) - s_.y, sz_ = (PZ) - s_.z;              \
    const float16 sr_ = (REACH) + s_.w;                                                 \
    const int16 sn_ = (sr_ >= 0.0f) & (sx_ * sx_ + sy_ * sy_ + sz_ * sz_ <= sr_ * sr_); \
    ANY16(sn_, OUT); } while (0)

/* For the float16 points (PX, PY, PZ) with per-lane reach REACH (float16, may shrink in
 * BODY; a negative reach visits nothing for that lane): every segment j (cluster order,
 * record S) whose bounding sphere comes within REACH of some lane, with D its exact distance
 * at the 16 lanes. */
#define VISIT_NEAR(PX, PY, PZ, REACH, J, S, D, BODY) do {                               \
    for (int c_ = 0; c_ < nclusters; ++c_) {                                            \
        int ca_; SPHERE_NEAR(clusters[c_], PX, PY, PZ, REACH, ca_);                    \
        if (!ca_) continue;                                                             \
        const int k1_ = (c_ + 1) * 16 < nseg ? (c_ + 1) * 16 : nseg;                    \
        for (int J = c_ * 16; J < k1_; ++J) {                                           \
            int a_; SPHERE_NEAR(spheres[J], PX, PY, PZ, REACH, a_);                   \
            if (!a_) continue;                                                          \
            const float16 S = segs[J];                                                  \
            float16 D;                                                                  \
            SC_DIST(float16, int16, VV_SQRT16, S, (PX), (PY), (PZ), D);                 \
            BODY                                                                        \
        }                                                                               \
    }                                                                                   \
} while (0)

#endif /* VV_CLUSTERS_H */
