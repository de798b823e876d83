/* sphere_cone.h -- signed distance to a sphere-cone (round cone), shared by every kernel.
 *
 * Corrected form of Lichtenberg et al. (VCBM 2019) Eq. 1-2 (see shared/reference/
 * algorithms.md section 1, pitfalls P1, P1b), arranged so that one square root per
 * (point, segment) pair suffices and every case test is done on squares.
 *
 * Segment record: one float16 (64 bytes), in the grid's local coordinates:
 *   s0 s1 s2  a      centre of the LARGER sphere (so r_d = ra - rb >= 0)
 *   s3 s4 s5  e      unit axis from a towards b
 *   s6        s      |b - a|
 *   s7        ra     radius at a
 *   s8        rb     radius at b
 *   s9        nA     r_d / s           (side: d = nA * x + nR * rho - ra)
 *   sa        nR     l / s             with l = sqrt(s^2 - r_d^2)
 *   sb        l2     l^2               (case tests)
 *   sc        rd2    r_d^2
 *   sd se     unused (0)
 *   sf        edge id, as the bits of an int (as_int(S.sf))
 * With x = <p - a, e> and rho^2 = |(p - a) x e|^2 (no cancellation near the axis):
 *   cap at a  iff  u < 0  iff  x < 0  or  l2 x^2 < rd2 rho^2        -> sqrt(x^2 + rho^2) - ra
 *   cap at b  iff  u > l  iff  x > s  and l2 (x-s)^2 > rd2 rho^2    -> sqrt((x-s)^2 + rho^2) - rb
 *   else                                                            -> nA x + nR rho - ra
 * A degenerate edge (one sphere contains the other, or zero length) is stored as the
 * larger sphere: e = (1,0,0), s = 0, l2 = 0, rd2 = 1, nA = 1, nR = 0, rb = ra; the tests
 * then always pick "cap at a" except on the ray rho = 0, x >= 0 where the side formula
 * gives x - ra = |p - a| - ra as well.
 *
 * Written as a macro, not a function: PoCL turns even inline functions into calls that
 * spill every live vector register (shared/reference/pocl-facts.md).
 *   FT: float type (float or float16), IT: its comparison type (int or int16),
 *   SQRT: square root macro for FT, S: the float16 segment record,
 *   PX PY PZ: query coordinates (FT or scalars), OUT: FT lvalue receiving the distance.
 */
#ifndef VV_SPHERE_CONE_H
#define VV_SPHERE_CONE_H

#include "vv_builtins.h"

#define VV_BIG 3.0e38f

/* SC_DIST_F: the same on the record's fields given one by one (scalars, or FT vectors when
 * every lane has its own segment). */
#define SC_DIST_F(FT, IT, SQRT, A0, A1, A2, E0, E1, E2, SL, RA, RB, NA, NR, L2, RD2,     \
                  PX, PY, PZ, OUT) do {                                              \
    FT sc_wx = (PX) - (A0), sc_wy = (PY) - (A1), sc_wz = (PZ) - (A2);               \
    FT sc_x = sc_wx * (E0) + sc_wy * (E1) + sc_wz * (E2);                           \
    FT sc_cx = sc_wy * (E2) - sc_wz * (E1);                                         \
    FT sc_cy = sc_wz * (E0) - sc_wx * (E2);                                         \
    FT sc_cz = sc_wx * (E1) - sc_wy * (E0);                                         \
    FT sc_r2 = sc_cx * sc_cx + sc_cy * sc_cy + sc_cz * sc_cz;                       \
    FT sc_x2 = sc_x * sc_x;                                                         \
    FT sc_xb = sc_x - (SL);                                                         \
    FT sc_xb2 = sc_xb * sc_xb;                                                      \
    FT sc_rr = (RD2) * sc_r2;                                                       \
    IT sc_ca = (sc_x < 0.0f) | ((L2) * sc_x2 < sc_rr);                              \
    IT sc_cb = (sc_xb > 0.0f) & ((L2) * sc_xb2 > sc_rr);                            \
    FT sc_arg = sc_ca ? sc_x2 + sc_r2 : (sc_cb ? sc_xb2 + sc_r2 : sc_r2);           \
    FT sc_sq = SQRT(sc_arg);                                                        \
    OUT = sc_ca ? sc_sq - (RA)                                                      \
                : (sc_cb ? sc_sq - (RB) : (NA) * sc_x + (NR) * sc_sq - (RA));       \
} while (0)

#define SC_DIST(FT, IT, SQRT, S, PX, PY, PZ, OUT)                                   \
    SC_DIST_F(FT, IT, SQRT, (S).s0, (S).s1, (S).s2, (S).s3, (S).s4, (S).s5, (S).s6, \
              (S).s7, (S).s8, (S).s9, (S).sa, (S).sb, (S).sc, PX, PY, PZ, OUT)

/* First intersection of rays with one sphere-cone (the round cone: both spheres and the
 * frustum tangent to them; convex, so its first boundary point is the least of (i) the
 * roots of the frustum's infinite cone whose axial coordinate lies on the tangent band and
 * (ii) the first roots of the two spheres; after Quilez's round-cone intersector, both cone
 * roots tested, in the stable quadratic form). Rays O + t D (D unit), O given RELATIVE to
 * the larger sphere's centre a (OAX OAY OAZ = O - a, kept small by the caller for float32
 * accuracy); OUT receives the first root t >= TLO, or VV_BIG.
 * With ba = s e, rr = ra - rb, d2 = s^2 - rr^2 (= l2, record field sb):
 *   m1 = <ba, oa>  m2 = <ba, D>  m3 = <D, oa>  m5 = <oa, oa>
 *   cone: k2 t^2 + 2 k1 t + k0 = 0, k2 = d2 - m2^2, k1 = d2 m3 - m1 m2 + m2 rr ra,
 *         k0 = d2 m5 - m1^2 + 2 m1 rr ra - s^2 ra^2; valid where 0 < m1 - ra rr + t m2 < d2
 *   sphere a: t = -m3 - sqrt(m3^2 - m5 + ra^2); sphere b: ob = oa - ba,
 *         t = -m6 - sqrt(m6^2 - m7 + rb^2), m6 = m3 - m2, m7 = m5 - 2 m1 + s^2. */
#define SC_RAY(FT, IT, SQRT, S, OAX, OAY, OAZ, DX, DY, DZ, TLO, OUT) do {          \
    const float sr_s = (S).s6, sr_ra = (S).s7, sr_rb = (S).s8, sr_d2 = (S).sb;      \
    const float sr_rr = sr_ra - sr_rb;                                              \
    const FT sr_ex = (OAX) * (S).s3 + (OAY) * (S).s4 + (OAZ) * (S).s5;              \
    const FT sr_m1 = sr_s * sr_ex;                                                  \
    const FT sr_m2 = sr_s * ((DX) * (S).s3 + (DY) * (S).s4 + (DZ) * (S).s5);        \
    const FT sr_m3 = (DX) * (OAX) + (DY) * (OAY) + (DZ) * (OAZ);                    \
    const FT sr_m5 = (OAX) * (OAX) + (OAY) * (OAY) + (OAZ) * (OAZ);                 \
    const FT sr_k2 = sr_d2 - sr_m2 * sr_m2;                                         \
    const FT sr_k1 = sr_d2 * sr_m3 - sr_m1 * sr_m2 + sr_m2 * (sr_rr * sr_ra);       \
    const FT sr_k0 = sr_d2 * sr_m5 - sr_m1 * sr_m1 + sr_m1 * (2.0f * sr_rr * sr_ra) \
                     - sr_s * sr_s * sr_ra * sr_ra;                                 \
    const FT sr_h = sr_k1 * sr_k1 - sr_k0 * sr_k2;                                  \
    const FT sr_sh = SQRT(sr_h > 0.0f ? sr_h : (FT)(0.0f));                         \
    const FT sr_q = sr_k1 > 0.0f ? -sr_k1 - sr_sh : -sr_k1 + sr_sh;                 \
    const IT sr_qok = (sr_h >= 0.0f) & (sr_q != 0.0f);                              \
    const FT sr_q1 = sr_qok ? sr_q : (FT)(1.0f);                                    \
    FT sr_ta = (sr_qok & (sr_k2 != 0.0f)) ? sr_q1 / (sr_k2 != 0.0f ? sr_k2 : (FT)(1.0f)) \
                                         : (FT)(VV_BIG);                            \
    FT sr_tb = sr_qok ? sr_k0 / sr_q1 : (FT)(VV_BIG);                               \
    const FT sr_y0 = sr_m1 - sr_ra * sr_rr;                                         \
    FT sr_ya = sr_y0 + sr_ta * sr_m2, sr_yb = sr_y0 + sr_tb * sr_m2;                \
    sr_ta = ((sr_ta >= (TLO)) & (sr_ya > 0.0f) & (sr_ya < sr_d2)) ? sr_ta : (FT)(VV_BIG); \
    sr_tb = ((sr_tb >= (TLO)) & (sr_yb > 0.0f) & (sr_yb < sr_d2)) ? sr_tb : (FT)(VV_BIG); \
    FT sr_t = sr_ta < sr_tb ? sr_ta : sr_tb;                                        \
    const FT sr_h1 = sr_m3 * sr_m3 - sr_m5 + sr_ra * sr_ra;                         \
    FT sr_t1 = -sr_m3 - SQRT(sr_h1 > 0.0f ? sr_h1 : (FT)(0.0f));                    \
    sr_t1 = ((sr_h1 >= 0.0f) & (sr_t1 >= (TLO))) ? sr_t1 : (FT)(VV_BIG);            \
    const FT sr_m6 = sr_m3 - sr_m2, sr_m7 = sr_m5 - 2.0f * sr_m1 + sr_s * sr_s;     \
    const FT sr_h2 = sr_m6 * sr_m6 - sr_m7 + sr_rb * sr_rb;                         \
    FT sr_t2 = -sr_m6 - SQRT(sr_h2 > 0.0f ? sr_h2 : (FT)(0.0f));                    \
    sr_t2 = ((sr_h2 >= 0.0f) & (sr_t2 >= (TLO))) ? sr_t2 : (FT)(VV_BIG);            \
    sr_t = sr_t1 < sr_t ? sr_t1 : sr_t;                                             \
    OUT = sr_t2 < sr_t ? sr_t2 : sr_t;                                              \
} while (0)

#endif /* VV_SPHERE_CONE_H */
