/* guiding.cl -- screen-space guiding field (seed paper Lichtenberg et al., VCBM 2019, section
 * 3.5). Equations, conventions and the numpy oracle: vesselvtk/render/guiding.py.
 *
 *   guide_init : Sobel of the linearised eye depth, contour test, z = normalised screen
 *                projection of the normal (the 2D normal of the image of u = n x v), tensor z z^T = (a^2, ab, b^2) and weight w_f
 *                (0 elsewhere). Output interleaved (H, W, 3) + (H, W), the layout of
 *                PullPush (pullpush.cl), which then reconstructs the tensor in place.
 *   guide_eigen: principal eigenvector of the reconstructed tensor, isotropic pixels take
 *                the first anisotropic 4-neighbour (x-1, x+1, y-1, y+1), else (1, 0);
 *                optionally turned by 90 degrees (ROTATE: the contour tangent).
 *
 * Compile-time settings (prepended by the host):
 *   MASK_T, FG(m)  mask element type and foreground test (segment ids: int, m >= 0;
 *                  float mask: m > 0.5f)
 *   ROTATE         0: principal eigenvector (projected normal); 1: its perpendicular
 *   ISO            relative anisotropy below which a tensor counts as isotropic
 * PoCL on CPU: operators, ternaries and __builtin_sqrtf only (built-ins are calls there);
 * VV_SQRT1 / VV_SQRT16 of vv_builtins.h select them.
 */
#include "vv_builtins.h"

/* The major eigenvector direction (EX, EY) of the symmetric 2x2 tensor [[A, B], [B, C]]
 * (theta = atan2(2B, A - C) / 2 without atan2; unnormalised, cos(theta) >= 0). */
#define EIG_DIR(A, B, C, EX, EY) {                                                     \
    const float _d = (A) - (C);                                                       \
    const float _r = VV_SQRT1(_d * _d + 4.0f * (B) * (B));                            \
    const float _s = (B) < 0.0f ? -1.0f : 1.0f;                                       \
    EX = _d >= 0.0f ? _d + _r : 2.0f * (B) * _s;                                      \
    EY = _d >= 0.0f ? 2.0f * (B) : (_r - _d) * _s; }

#define BIG 1.0e15f

/* linear eye depth of z-buffer value d: -z_eye = -(P23 - ndc P33) / (ndc P32 - P22) */
#define LIN(d, fg) ((fg) ? -(pz.y - (2.0f * (d) - 1.0f) * pz.w) / \
                           ((2.0f * (d) - 1.0f) * pz.z - pz.x) : BIG)

__kernel void guide_init(__global const float* depth, __global const float* normal,
                         __global const float* position, __global const MASK_T* mask,
                         const int W, const int H,
                         const float4 pz,            /* P22 P23 P32 P33 */
                         const float4 m0, const float4 m1, const float4 m3, /* VP rows */
                         const float4 vr,            /* eye (w = 1) or view dir (w = 0) */
                         const float thr2, const float wf,
                         __global float* tensor, __global float* weight)
{
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= W || y >= H) return;
    const int xl = x > 0 ? x - 1 : 0, xr = x + 1 < W ? x + 1 : W - 1;
    const int yb = y > 0 ? y - 1 : 0, yt = y + 1 < H ? y + 1 : H - 1;
    const int rb = W * yb, rc = W * y, rt = W * yt;
    const int i = rc + x;
    const MASK_T mc = mask[i];
    float g0 = 0.0f, g1 = 0.0f, g2 = 0.0f, wo = 0.0f;
    if (FG(mc)) {
        MASK_T m;
        float d;
        m = mask[rb + xl]; d = depth[rb + xl]; const float z00 = LIN(d, FG(m));
        m = mask[rb + x];  d = depth[rb + x];  const float z01 = LIN(d, FG(m));
        m = mask[rb + xr]; d = depth[rb + xr]; const float z02 = LIN(d, FG(m));
        m = mask[rc + xl]; d = depth[rc + xl]; const float z10 = LIN(d, FG(m));
        m = mask[rc + xr]; d = depth[rc + xr]; const float z12 = LIN(d, FG(m));
        m = mask[rt + xl]; d = depth[rt + xl]; const float z20 = LIN(d, FG(m));
        m = mask[rt + x];  d = depth[rt + x];  const float z21 = LIN(d, FG(m));
        m = mask[rt + xr]; d = depth[rt + xr]; const float z22 = LIN(d, FG(m));
        const float gx = ((z02 - z00) + 2.0f * (z12 - z10)) + (z22 - z20);
        const float gy = ((z20 - z00) + 2.0f * (z21 - z01)) + (z22 - z02);
        /* a background neighbour: a silhouette, a contour whatever the Sobel sum (the BIG of
         * background neighbours on both sides cancelled there, and absorbed the depths
         * beside them in float32: thin vessels lost their contours) */
        const float hb = 0.5f * BIG;
        const int bg = z00 >= hb || z01 >= hb || z02 >= hb || z10 >= hb || z12 >= hb
                       || z20 >= hb || z21 >= hb || z22 >= hb;
        if (bg || gx * gx + gy * gy > thr2) {
            const float px = position[3 * i], py = position[3 * i + 1],
                        pw = position[3 * i + 2];
            const float nx = normal[3 * i], ny = normal[3 * i + 1], nz = normal[3 * i + 2];
            /* u = n x v, v = view ray at p (vr.w = 1: eye at vr.xyz; 0: direction vr.xyz) */
            const float vx = vr.w > 0.0f ? px - vr.x : vr.x;
            const float vy = vr.w > 0.0f ? py - vr.y : vr.y;
            const float vz = vr.w > 0.0f ? pw - vr.z : vr.z;
            const float ux = ny * vz - nz * vy, uy = nz * vx - nx * vz, uz = nx * vy - ny * vx;
            const float qx = m0.x * px + m0.y * py + m0.z * pw + m0.w;
            const float qy = m1.x * px + m1.y * py + m1.z * pw + m1.w;
            const float qw = m3.x * px + m3.y * py + m3.z * pw + m3.w;
            const float cx = m0.x * ux + m0.y * uy + m0.z * uz;
            const float cy = m1.x * ux + m1.y * uy + m1.z * uz;
            const float cw = m3.x * ux + m3.y * uy + m3.z * uz;
            /* screen normal z = perpendicular (-b', a') of the image direction of u */
            const float a = -(float)H * (cy * qw - qy * cw);
            const float b = (float)W * (cx * qw - qx * cw);
            const float l2 = a * a + b * b;
            if (l2 > 1e-30f) {
                const float inv = 1.0f / l2;
                g0 = a * a * inv; g1 = a * b * inv; g2 = b * b * inv;
                wo = wf;
            }
        }
    }
    tensor[3 * i] = g0; tensor[3 * i + 1] = g1; tensor[3 * i + 2] = g2;
    weight[i] = wo;
}

/* anisotropic?  r^2 = (A - C)^2 + 4 B^2 > ISO^2 (A + C)^2 (and A + C > 0) */
#define ANISO(A, B, C) (((A) - (C)) * ((A) - (C)) + 4.0f * (B) * (B) > \
                        ISO * ISO * ((A) + (C)) * ((A) + (C)) + 1e-30f)

__kernel void guide_eigen(__global const float* tensor, const int W, const int H,
                          __global float* field)
{
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= W || y >= H) return;
    const int i = x + W * y;
    /* branch-free: every neighbour is read (clamped index), the first anisotropic one is
     * chosen by ternaries (order: self, x-1, x+1, y-1, y+1) */
    const int jl = x > 0 ? i - 1 : i, jr = x + 1 < W ? i + 1 : i;
    const int jb = y > 0 ? i - W : i, jt = y + 1 < H ? i + W : i;
    float A = tensor[3 * i], B = tensor[3 * i + 1], C = tensor[3 * i + 2];
    int ok = ANISO(A, B, C);
#define TRY(jj) { \
        const float a2 = tensor[3 * (jj)], b2 = tensor[3 * (jj) + 1], c2 = tensor[3 * (jj) + 2]; \
        const int take = !ok && ANISO(a2, b2, c2); \
        A = take ? a2 : A; B = take ? b2 : B; C = take ? c2 : C; ok = ok | take; }
    TRY(jl) TRY(jr) TRY(jb) TRY(jt)
#undef TRY
    /* theta = atan2(2B, A - C) / 2 as a vector with cos(theta) >= 0, no atan2 */
    float ex, ey;
    EIG_DIR(A, B, C, ex, ey)
    const float l2 = ex * ex + ey * ey;
    const int good = ok && l2 > 1e-30f;
    const float inv = good ? 1.0f / VV_SQRT1(l2) : 0.0f;
    ex = good ? ex * inv : 1.0f;
    ey = good ? ey * inv : 0.0f;
#if ROTATE
    field[2 * i] = -ey; field[2 * i + 1] = ex;
#else
    field[2 * i] = ex; field[2 * i + 1] = ey;
#endif
}

/* ===================================================================================== *
 * Fused planar float16 path (GuidingField impl="fused"): the same equations as
 * guide_init + PullPush(C=3, NPOS=3, pull_h="sum", FACTOR = 1 / (d2 + EPS)) + guide_eigen.
 *
 *   gp_init_pull : contour tensors of 2 x 32 fine pixels AND their pull to 16 level-1
 *                  pixels (one work-item); level 0 is kept as two planes t0 = a^2/l2 (-1:
 *                  weight 0), t1 = ab/l2 (t2 = 1 - t0 for a unit z).
 *   gp_pull      : one level l >= 1 -> l + 1, 16 coarse pixels of a row per work-item.
 *   gp_tiny      : every level from l0 to the 1x1 top and back, one work-item (no launches).
 *   gp_push      : one level l + 1 -> l >= 1 in place, 16 fine pixels per work-item.
 *   gp_push_eigen: level 1 -> 0 push and blend, then the principal eigenvector; the rare
 *                  isotropic lanes recompute their 4-neighbours' tensors (scalar), so no
 *                  level-0 tensor is ever stored. mode 1 writes the tensor instead.
 *
 * Levels l >= 1 live in one buffer: level l at offset off_l, 7 planes (0 weight, 1-3 tensor
 * A B C, 4-6 mean position) of N_l floats each, rows of pitch S_l = roundup(W_l, 32). Lanes
 * past W_l are padding: they are written with finite values (zero weight) and never used
 * unmasked, the buffer is zero-filled once. Needs an integer k. Any width: the last span of
 * a row whose width is not a multiple of 32 (gp_init_pull) or 16 (gp_push_eigen) is partial
 * ("part"): it gathers its pixels one by one, columns past W - 1 reading column W - 1 (the
 * border rule of guide_init), masks their contours and stores only the columns < W.
 * Compile-time: EPS (factor) in addition to the settings above; MASK16 the 16-lane mask type.
 * ===================================================================================== */
#define GP_L16 ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define GP_Z16 ((float16)0.0f)
#define GP_LD(p) (*(__global const float16*)(p))
#define GP_LD8(p) (*(__global const float8*)(p))
#define GP_ST(p) (*(__global float16*)(p))
#define GP_CL(v) ((v) > 1.0f ? (float16)1.0f : ((v) > 0.0f ? (v) : GP_Z16))
#define GP_EVEN(a, b) ((float16)((a).even, (b).even))
#define GP_ODD(a, b) ((float16)((a).odd, (b).odd))
#define GP_ZIPLO(e, o) ((float16)((e).s0, (o).s0, (e).s1, (o).s1, (e).s2, (o).s2, (e).s3, \
    (o).s3, (e).s4, (o).s4, (e).s5, (o).s5, (e).s6, (o).s6, (e).s7, (o).s7))
#define GP_ZIPHI(e, o) ((float16)((e).s8, (o).s8, (e).s9, (o).s9, (e).sa, (o).sa, (e).sb, \
    (o).sb, (e).sc, (o).sc, (e).sd, (o).sd, (e).se, (o).se, (e).sf, (o).sf))
/* channel 0, 1, 2 of 16 interleaved triples held in A, B, C (48 floats) */
#define GP_CH0(A, B, C) ((float16)((A).s0, (A).s3, (A).s6, (A).s9, (A).sc, (A).sf, (B).s2, \
    (B).s5, (B).s8, (B).sb, (B).se, (C).s1, (C).s4, (C).s7, (C).sa, (C).sd))
#define GP_CH1(A, B, C) ((float16)((A).s1, (A).s4, (A).s7, (A).sa, (A).sd, (B).s0, (B).s3, \
    (B).s6, (B).s9, (B).sc, (B).sf, (C).s2, (C).s5, (C).s8, (C).sb, (C).se))
#define GP_CH2(A, B, C) ((float16)((A).s2, (A).s5, (A).s8, (A).sb, (A).se, (B).s1, (B).s4, \
    (B).s7, (B).sa, (B).sd, (C).s0, (C).s3, (C).s6, (C).s9, (C).sc, (C).sf))
/* odd lanes moved right by one (left neighbours of the even lanes), even lanes moved left */
#define GP_SR(o, l) ((float16)((l), (o).s0, (o).s1, (o).s2, (o).s3, (o).s4, (o).s5, (o).s6, \
    (o).s7, (o).s8, (o).s9, (o).sa, (o).sb, (o).sc, (o).sd, (o).se))
#define GP_SL(e, r) ((float16)((e).s1, (e).s2, (e).s3, (e).s4, (e).s5, (e).s6, (e).s7, \
    (e).s8, (e).s9, (e).sa, (e).sb, (e).sc, (e).sd, (e).se, (e).sf, (r)))
/* A+ of 16 fine lanes from 8 coarse pixels c and the left / right ones (see pullpush.cl) */
#define GP_PAR(c) ((float16)((c).s0, (c).s0, (c).s1, (c).s1, (c).s2, (c).s2, (c).s3, (c).s3, \
    (c).s4, (c).s4, (c).s5, (c).s5, (c).s6, (c).s6, (c).s7, (c).s7))
#define GP_NB(c, l, r) ((float16)((l), (c).s1, (c).s0, (c).s2, (c).s1, (c).s3, (c).s2, \
    (c).s4, (c).s3, (c).s5, (c).s4, (c).s6, (c).s5, (c).s7, (c).s6, (r)))
/* square roots: VV_SQRT16 of vv_builtins.h (clang's built-in per lane on PoCL; sqrt() is an
 * out-of-line call there, measured no faster as a whole-vector AVX-512 intrinsic either) */

/* alpha = 1 - (1 - w)^k by unrolled squarings (integer k = kbits), as pullpush.cl */
#define GP_ALPHA(al, wi, T, ZERO) { \
    T p_ = 1.0f - (wi), pk_ = 1.0f + ZERO; \
    for (int b_ = 0; b_ < 12; ++b_) { \
        if (kbits & (1 << b_)) { pk_ = pk_ * p_; pk_ = pk_ > 1e-18f ? pk_ : ZERO; } \
        if (kbits >> (b_ + 1)) { p_ = p_ * p_; p_ = p_ > 1e-12f ? p_ : ZERO; } \
    } \
    al = 1.0f - pk_; }

/* ---- pull, level l >= 1 (planar) -> l + 1: coarse lanes X..X+15 of row Y ---- */
#define GP_PULL_G(c) { \
    a_ = GP_LD(r0_ + (c) * (Nf)); b_ = GP_LD(r0_ + (c) * (Nf) + 16); \
    s_ = we0_ * GP_EVEN(a_, b_) + wo0_ * GP_ODD(a_, b_); \
    a_ = GP_LD(r1_ + (c) * (Nf)); b_ = GP_LD(r1_ + (c) * (Nf) + 16); \
    s_ = (we1_ * GP_EVEN(a_, b_) + wo1_ * GP_ODD(a_, b_)) + s_; \
    GP_ST(o_ + (c) * (Nc)) = s_ * inv_; }
#define GP_PULL_P(c) { \
    a_ = GP_LD(r0_ + (c) * (Nf)); b_ = GP_LD(r0_ + (c) * (Nf) + 16); \
    s_ = (ve_ ? GP_EVEN(a_, b_) : GP_Z16) + (vo_ ? GP_ODD(a_, b_) : GP_Z16); \
    a_ = GP_LD(r1_ + (c) * (Nf)); b_ = GP_LD(r1_ + (c) * (Nf) + 16); \
    s_ = ((ve1_ ? GP_EVEN(a_, b_) : GP_Z16) + (vo1_ ? GP_ODD(a_, b_) : GP_Z16)) + s_; \
    GP_ST(o_ + (c) * (Nc)) = s_ * icnt_; }
#define GP_PULL(F, Sf, Wf, Hf, Nf, G, Sc, Wc, Nc, X, Y) { \
    const int y0_ = 2 * (Y), hy_ = y0_ + 1 < (Hf); \
    const int y1_ = hy_ ? y0_ + 1 : y0_; \
    const int16 xc_ = (X) + GP_L16; \
    const int16 ve_ = xc_ < (Wc), vo_ = 2 * xc_ + 1 < (Wf); \
    const int16 ve1_ = hy_ ? ve_ : (int16)0, vo1_ = hy_ ? vo_ : (int16)0; \
    __global const float* r0_ = (F) + (Sf) * y0_ + 2 * (X); \
    __global const float* r1_ = (F) + (Sf) * y1_ + 2 * (X); \
    __global float* o_ = (G) + (Sc) * (Y) + (X); \
    float16 a_, b_, s_; \
    a_ = GP_LD(r0_); b_ = GP_LD(r0_ + 16); \
    const float16 we0_ = ve_ ? GP_EVEN(a_, b_) : GP_Z16, wo0_ = vo_ ? GP_ODD(a_, b_) : GP_Z16; \
    a_ = GP_LD(r1_); b_ = GP_LD(r1_ + 16); \
    const float16 we1_ = ve1_ ? GP_EVEN(a_, b_) : GP_Z16; \
    const float16 wo1_ = vo1_ ? GP_ODD(a_, b_) : GP_Z16; \
    const float16 sw_ = (we0_ + wo0_) + (we1_ + wo1_); \
    const float16 inv_ = sw_ > 0.0f ? 1.0f / sw_ : GP_Z16; \
    GP_ST(o_) = sw_ > 1.0f ? (float16)1.0f : sw_; \
    GP_PULL_G(1) GP_PULL_G(2) GP_PULL_G(3) \
    const float16 cnt_ = ((ve_ ? (float16)1.0f : GP_Z16) + (vo_ ? (float16)1.0f : GP_Z16)) * \
                         (hy_ ? 2.0f : 1.0f); \
    const float16 icnt_ = cnt_ > 0.0f ? 1.0f / cnt_ : GP_Z16; \
    GP_PULL_P(4) GP_PULL_P(5) GP_PULL_P(6) }

/* ---- push from a planar coarse level G into 16 fine lanes x..x+15 of row y ---- */
#define GP_PUSH_SETUP(x, y, Wc, Hc) \
    const int m_ = (x) >> 1, Q_ = (y) >> 1; \
    int ny_ = ((y) & 1) ? Q_ + 1 : Q_ - 1; \
    const int iny_ = ny_ >= 0 && ny_ < (Hc); \
    ny_ = iny_ ? ny_ : Q_; \
    const float hyp_ = iny_ ? ha : 1.0f, hyn_ = iny_ ? hb : 0.0f; \
    const int16 xl_ = (x) + GP_L16; \
    const int16 P_ = xl_ >> 1; \
    const int16 nb_ = (xl_ & 1) != 0 ? P_ + 1 : P_ - 1; \
    const int16 inx_ = (nb_ >= 0) & (nb_ < (Wc)); \
    const float16 hxp_ = inx_ ? (float16)ha : (float16)1.0f; \
    const float16 hxn_ = inx_ ? (float16)hb : GP_Z16; \
    const int il_ = m_ > 0 ? m_ - 1 : m_, ir_ = m_ + 8; \
    float16 den_ = GP_Z16, hs_ = GP_Z16, s0_ = GP_Z16, s1_ = GP_Z16, s2_ = GP_Z16;
#define GP_PUSH_D(c, p) { \
    c8_ = GP_LD8(cr_ + (c) * (Nc) + m_); \
    cl_ = cr_[(c) * (Nc) + il_]; cr2_ = cr_[(c) * (Nc) + ir_]; \
    e_ = GP_PAR(c8_) - (p); dP_ = e_ * e_ + dP_; \
    e_ = GP_NB(c8_, cl_, cr2_) - (p); dN_ = e_ * e_ + dN_; }
#define GP_PUSH_G(c, s) { \
    c8_ = GP_LD8(cr_ + (c) * (Nc) + m_); \
    cl_ = cr_[(c) * (Nc) + il_]; cr2_ = cr_[(c) * (Nc) + ir_]; \
    s = (aP_ * GP_PAR(c8_) + aN_ * GP_NB(c8_, cl_, cr2_)) + s; }
#define GP_HPN(hy) \
    const float16 hP_ = (hy) * hxp_ / (dP_ + EPS), hN_ = (hy) * hxn_ / (dN_ + EPS);
#define GP_PUSH_ROW(G, Sc, Nc, R, hy, p0, p1, p2) { \
    __global const float* cr_ = (G) + (Sc) * (R); \
    float8 c8_; float cl_, cr2_; float16 e_, dP_ = GP_Z16, dN_ = GP_Z16; \
    GP_PUSH_D(4, p0) GP_PUSH_D(5, p1) GP_PUSH_D(6, p2) \
    GP_HPN(hy) \
    c8_ = GP_LD8(cr_ + m_); cl_ = cr_[il_]; cr2_ = cr_[ir_]; \
    const float16 aP_ = hP_ * GP_PAR(c8_), aN_ = hN_ * GP_NB(c8_, cl_, cr2_); \
    den_ = (aP_ + aN_) + den_; hs_ = (hP_ + hN_) + hs_; \
    GP_PUSH_G(1, s0_) GP_PUSH_G(2, s1_) GP_PUSH_G(3, s2_) }
/* blend of the pushed (den_, hs_, s*_) with the pulled (wi, gi): results in place */
#define GP_BLEND(wi, g0, g1, g2, wn) { \
    const float16 what_ = hs_ > 0.0f ? den_ / hs_ : GP_Z16; \
    const float16 idn_ = den_ > 0.0f ? 1.0f / den_ : GP_Z16; \
    float16 al_; \
    GP_ALPHA(al_, wi, float16, GP_Z16) \
    float16 gh_; \
    gh_ = s0_ * idn_; g0 = al_ >= 1.0f ? g0 : (al_ > 0.0f ? al_ * (g0 - gh_) + gh_ : gh_); \
    gh_ = s1_ * idn_; g1 = al_ >= 1.0f ? g1 : (al_ > 0.0f ? al_ * (g1 - gh_) + gh_ : gh_); \
    gh_ = s2_ * idn_; g2 = al_ >= 1.0f ? g2 : (al_ > 0.0f ? al_ * (g2 - gh_) + gh_ : gh_); \
    wn = al_ * ((wi) - what_) + what_; wn = GP_CL(wn); }
#define GP_PUSH(G, Sc, Wc, Hc, Nc, F, Sf, Nf, x, y) { \
    GP_PUSH_SETUP(x, y, Wc, Hc) \
    __global float* fi_ = (F) + (Sf) * (y) + (x); \
    { const float16 p0_ = GP_LD(fi_ + 4 * (Nf)), p1_ = GP_LD(fi_ + 5 * (Nf)), \
                    p2_ = GP_LD(fi_ + 6 * (Nf)); \
      GP_PUSH_ROW(G, Sc, Nc, Q_, hyp_, p0_, p1_, p2_) \
      GP_PUSH_ROW(G, Sc, Nc, ny_, hyn_, p0_, p1_, p2_) } \
    const float16 wi_ = GP_LD(fi_); \
    float16 g0_ = GP_LD(fi_ + (Nf)), g1_ = GP_LD(fi_ + 2 * (Nf)), g2_ = GP_LD(fi_ + 3 * (Nf)); \
    float16 wn_; \
    GP_BLEND(wi_, g0_, g1_, g2_, wn_) \
    GP_ST(fi_) = wn_; GP_ST(fi_ + (Nf)) = g0_; GP_ST(fi_ + 2 * (Nf)) = g1_; \
    GP_ST(fi_ + 3 * (Nf)) = g2_; }

/* level table: 8 ints per level l >= 1: offset, pitch S, W, H, plane stride N */

__kernel void gp_pull(__global float* base, __global const int* meta, const int l)
{
    const int X = 16 * get_global_id(0), Y = get_global_id(1);
    __global const int* f = meta + 8 * l;
    __global const int* c = f + 8;
    const int Sf = f[1], Wf = f[2], Hf = f[3], Nf = f[4];
    const int Sc = c[1], Wc = c[2], Nc = c[4];
    if (X >= Wc || Y >= c[3]) return;
    __global float* F = base + f[0];
    __global float* G = base + c[0];
    GP_PULL(F, Sf, Wf, Hf, Nf, G, Sc, Wc, Nc, X, Y)
}

__kernel void gp_push(__global float* base, __global const int* meta, const int l,
                      const float ha, const float hb, const int kbits)
{
    const int x = 16 * get_global_id(0), y = get_global_id(1);
    __global const int* f = meta + 8 * l;
    __global const int* c = f + 8;
    const int Sf = f[1], Nf = f[4];
    const int Sc = c[1], Wc = c[2], Hc = c[3], Nc = c[4];
    if (x >= f[2] || y >= f[3]) return;
    __global float* F = base + f[0];
    __global const float* G = base + c[0];
    GP_PUSH(G, Sc, Wc, Hc, Nc, F, Sf, Nf, x, y)
}

/* every level from l0 down to the top (nl levels in all) and back up to l0 */
__kernel void gp_tiny(__global float* base, __global const int* meta, const int l0,
                      const int nl, const float ha, const float hb, const int kbits)
{
    for (int l = l0; l < nl - 1; ++l) {
        __global const int* f = meta + 8 * l;
        __global const int* c = f + 8;
        const int Sf = f[1], Wf = f[2], Hf = f[3], Nf = f[4];
        const int Sc = c[1], Wc = c[2], Hc = c[3], Nc = c[4];
        __global float* F = base + f[0];
        __global float* G = base + c[0];
        for (int Y = 0; Y < Hc; ++Y)
            for (int X = 0; X < Wc; X += 16)
                GP_PULL(F, Sf, Wf, Hf, Nf, G, Sc, Wc, Nc, X, Y)
    }
    for (int l = nl - 2; l >= l0; --l) {
        __global const int* f = meta + 8 * l;
        __global const int* c = f + 8;
        const int Sf = f[1], Wf = f[2], Hf = f[3], Nf = f[4];
        const int Sc = c[1], Wc = c[2], Hc = c[3], Nc = c[4];
        __global float* F = base + f[0];
        __global const float* G = base + c[0];
        for (int y = 0; y < Hf; ++y)
            for (int x = 0; x < Wf; x += 16)
                GP_PUSH(G, Sc, Wc, Hc, Nc, F, Sf, Nf, x, y)
    }
}

/* ---- level 0: contour tensors fused with the first pull ---- */
/* level-0 rows are W floats apart: aligned to 64 bytes only where W % 16 == 0, so the
 * level-0 images are read and written through vector types aligned to their element */
typedef float gp_f16u __attribute__((ext_vector_type(16), aligned(4)));
typedef MASK_T gp_m16u __attribute__((ext_vector_type(16), aligned(4)));
#define GP_LDU(p) (*(__global const gp_f16u*)(p))
#define GP_STU(p) (*(__global gp_f16u*)(p))
#define GP_COL(c) ((c) < W ? (c) : W - 1)   /* a partial span's column, clamped */
#define GP_NS ((W + 31) >> 5)               /* flag ints a row: one a 32-column span */
/* the 32 pixels (E, O interleaved) of a partial span from column x0 into row, columns < W */
#define GP_ST_PART(row, e, o) { \
    float pe_[16] __attribute__((aligned(64))), po_[16] __attribute__((aligned(64))); \
    *(float16*)pe_ = (e); *(float16*)po_ = (o); \
    for (int p_ = 0; p_ < 32 && x0 + p_ < W; ++p_) \
        (row)[x0 + p_] = (p_ & 1) ? po_[p_ >> 1] : pe_[p_ >> 1]; }
#define GP_LIN(d, fg) ((fg) ? -(pz.y - (2.0f * (d) - 1.0f) * pz.w) / \
                              ((2.0f * (d) - 1.0f) * pz.z - pz.x) : (float16)BIG)
/* linear depth of row r: even lanes E, odd lanes O (fine columns x0 + 2 l (+ 1)), and the
 * replicated-border neighbours left of x0 (L) and right of x0 + 31 (R) */
#define GP_ZROW(r, E, O, L, R) { \
    const int o_ = W * (r); \
    float16 za_, zb_; \
    if (part) { \
        float zp_[32] __attribute__((aligned(64))); \
        for (int p_ = 0; p_ < 32; ++p_) { \
            const int k_ = o_ + GP_COL(x0 + p_); \
            const MASK_T mp_ = mask[k_]; \
            zp_[p_] = LIN(depth[k_], FG(mp_)); } \
        za_ = *(float16*)zp_; zb_ = *(float16*)(zp_ + 16); \
    } else { \
        const float16 da_ = GP_LDU(depth + o_ + x0), db_ = GP_LDU(depth + o_ + x0 + 16); \
        const MASK16 ma_ = *(__global const gp_m16u*)(mask + o_ + x0); \
        const MASK16 mb_ = *(__global const gp_m16u*)(mask + o_ + x0 + 16); \
        za_ = GP_LIN(da_, FG(ma_)); zb_ = GP_LIN(db_, FG(mb_)); } \
    E = GP_EVEN(za_, zb_); O = GP_ODD(za_, zb_); \
    MASK_T m_; float d_; \
    m_ = mask[o_ + xl]; d_ = depth[o_ + xl]; L = LIN(d_, FG(m_)); \
    m_ = mask[o_ + xr]; d_ = depth[o_ + xr]; R = LIN(d_, FG(m_)); }
/* contour lanes: a foreground centre (c11 < BIG / 2) with a background neighbour (a
 * silhouette) or a Sobel magnitude^2 > thr2 (guide_init's rule) */
#define GP_SOBEL(c00, c01, c02, c10, c11, c12, c20, c21, c22, out) { \
    const float16 gx_ = (((c02) - (c00)) + 2.0f * ((c12) - (c10))) + ((c22) - (c20)); \
    const float16 gy_ = (((c20) - (c00)) + 2.0f * ((c21) - (c01))) + ((c22) - (c02)); \
    const float hb_ = 0.5f * BIG; \
    const int16 bg_ = ((c00) >= hb_) | ((c01) >= hb_) | ((c02) >= hb_) | ((c10) >= hb_) | \
                      ((c12) >= hb_) | ((c20) >= hb_) | ((c21) >= hb_) | ((c22) >= hb_); \
    out = ((c11) < 0.5f * BIG) & (bg_ | (gx_ * gx_ + gy_ * gy_ > thr2)); }
/* position / normal channels of the 32 fine pixels of row r: even (E*) and odd (O*) lanes */
#define GP_TRIPLES(buf, r, E0, E1, E2, O0, O1, O2) { \
    float16 A_, B_, C_, D_, E_, F_; \
    if (part) { \
        float t_[96] __attribute__((aligned(64))); \
        for (int p_ = 0; p_ < 32; ++p_) { \
            const int k_ = 3 * (W * (r) + GP_COL(x0 + p_)); \
            t_[3 * p_] = (buf)[k_]; t_[3 * p_ + 1] = (buf)[k_ + 1]; \
            t_[3 * p_ + 2] = (buf)[k_ + 2]; } \
        A_ = *(float16*)t_; B_ = *(float16*)(t_ + 16); C_ = *(float16*)(t_ + 32); \
        D_ = *(float16*)(t_ + 48); E_ = *(float16*)(t_ + 64); F_ = *(float16*)(t_ + 80); \
    } else { \
        __global const float* q_ = (buf) + 3 * (W * (r) + x0); \
        A_ = GP_LDU(q_); B_ = GP_LDU(q_ + 16); C_ = GP_LDU(q_ + 32); \
        D_ = GP_LDU(q_ + 48); E_ = GP_LDU(q_ + 64); F_ = GP_LDU(q_ + 80); } \
    float16 lo_, hi_; \
    lo_ = GP_CH0(A_, B_, C_); hi_ = GP_CH0(D_, E_, F_); E0 = GP_EVEN(lo_, hi_); O0 = GP_ODD(lo_, hi_); \
    lo_ = GP_CH1(A_, B_, C_); hi_ = GP_CH1(D_, E_, F_); E1 = GP_EVEN(lo_, hi_); O1 = GP_ODD(lo_, hi_); \
    lo_ = GP_CH2(A_, B_, C_); hi_ = GP_CH2(D_, E_, F_); E2 = GP_EVEN(lo_, hi_); O2 = GP_ODD(lo_, hi_); }
/* tensor z z^T and weight of 16 lanes (guide_init's formulas) */
#define GP_TENSOR(px, py, pw, nx, ny, nz, cont, T0, T1, T2, WT) { \
    const float16 vx_ = vr.w > 0.0f ? (px) - vr.x : (float16)vr.x; \
    const float16 vy_ = vr.w > 0.0f ? (py) - vr.y : (float16)vr.y; \
    const float16 vz_ = vr.w > 0.0f ? (pw) - vr.z : (float16)vr.z; \
    const float16 ux_ = (ny) * vz_ - (nz) * vy_, uy_ = (nz) * vx_ - (nx) * vz_; \
    const float16 uz_ = (nx) * vy_ - (ny) * vx_; \
    const float16 qx_ = m0.x * (px) + m0.y * (py) + m0.z * (pw) + m0.w; \
    const float16 qy_ = m1.x * (px) + m1.y * (py) + m1.z * (pw) + m1.w; \
    const float16 qw_ = m3.x * (px) + m3.y * (py) + m3.z * (pw) + m3.w; \
    const float16 cx_ = m0.x * ux_ + m0.y * uy_ + m0.z * uz_; \
    const float16 cy_ = m1.x * ux_ + m1.y * uy_ + m1.z * uz_; \
    const float16 cw_ = m3.x * ux_ + m3.y * uy_ + m3.z * uz_; \
    const float16 a_ = -(float)H * (cy_ * qw_ - qy_ * cw_); \
    const float16 b_ = (float)W * (cx_ * qw_ - qx_ * cw_); \
    const float16 l2_ = a_ * a_ + b_ * b_; \
    const int16 ok_ = (cont) & (l2_ > 1e-30f); \
    const float16 inv_ = ok_ ? 1.0f / l2_ : GP_Z16; \
    T0 = a_ * a_ * inv_; T1 = a_ * b_ * inv_; T2 = b_ * b_ * inv_; \
    WT = ok_ ? (float16)wf : GP_Z16; }

__kernel void gp_init_pull(__global const float* depth, __global const float* normal,
                           __global const float* position, __global const MASK_T* mask,
                           const int W, const int H,
                           const float4 pz, const float4 m0, const float4 m1, const float4 m3,
                           const float4 vr, const float thr2, const float wf,
                           __global float* t01, __global int* flag, __global float* G,
                           const int Sc, const int Nc)
{
    const int X = 16 * get_global_id(0), Y = get_global_id(1);
    const int x0 = 2 * X, y0 = 2 * Y, hy = y0 + 1 < H;
    if (x0 >= W || y0 >= H) return;
    const int y1 = hy ? y0 + 1 : y0;
    const int ya = y0 > 0 ? y0 - 1 : 0, yd = y1 + 1 < H ? y1 + 1 : y1;
    const int xl = x0 > 0 ? x0 - 1 : 0, xr = x0 + 32 < W ? x0 + 32 : W - 1;
    const int part = x0 + 32 > W;   /* the last span of a row, partial */
    int16 cEb, cOb, cEc, cOc;   /* contour lanes of rows y0 (b) and y1 (c) */
    {
        float16 Ea, Oa, Eb, Ob, Ec, Oc, Ed, Od;
        float La, Ra, Lb, Rb, Lc, Rc, Ld, Rd;
        GP_ZROW(ya, Ea, Oa, La, Ra) GP_ZROW(y0, Eb, Ob, Lb, Rb)
        GP_ZROW(y1, Ec, Oc, Lc, Rc) GP_ZROW(yd, Ed, Od, Ld, Rd)
        GP_SOBEL(GP_SR(Oa, La), Ea, Oa, GP_SR(Ob, Lb), Eb, Ob, GP_SR(Oc, Lc), Ec, Oc, cEb)
        GP_SOBEL(Ea, Oa, GP_SL(Ea, Ra), Eb, Ob, GP_SL(Eb, Rb), Ec, Oc, GP_SL(Ec, Rc), cOb)
        GP_SOBEL(GP_SR(Ob, Lb), Eb, Ob, GP_SR(Oc, Lc), Ec, Oc, GP_SR(Od, Ld), Ed, Od, cEc)
        GP_SOBEL(Eb, Ob, GP_SL(Eb, Rb), Ec, Oc, GP_SL(Ec, Rc), Ed, Od, GP_SL(Ed, Rd), cOc)
    }
    if (part) {   /* no contour on the columns past the image */
        const int16 ce = x0 + 2 * GP_L16 < W, co = x0 + 2 * GP_L16 + 1 < W;
        cEb &= ce; cOb &= co; cEc &= ce; cOc &= co;
    }
    const int16 u16 = (cEb | cOb) | (cEc | cOc);
    const int8 u8 = u16.lo | u16.hi;
    const int4 u4 = u8.lo | u8.hi;
    const int2 u2 = u4.lo | u4.hi;
    const int anyc = u2.x | u2.y;
    float16 pEb0, pEb1, pEb2, pOb0, pOb1, pOb2, pEc0, pEc1, pEc2, pOc0, pOc1, pOc2;
    GP_TRIPLES(position, y0, pEb0, pEb1, pEb2, pOb0, pOb1, pOb2)
    GP_TRIPLES(position, y1, pEc0, pEc1, pEc2, pOc0, pOc1, pOc2)
    float16 tEb0 = GP_Z16, tEb1 = GP_Z16, tEb2 = GP_Z16, wEb = GP_Z16;
    float16 tOb0 = GP_Z16, tOb1 = GP_Z16, tOb2 = GP_Z16, wOb = GP_Z16;
    float16 tEc0 = GP_Z16, tEc1 = GP_Z16, tEc2 = GP_Z16, wEc = GP_Z16;
    float16 tOc0 = GP_Z16, tOc1 = GP_Z16, tOc2 = GP_Z16, wOc = GP_Z16;
    if (anyc) {
        float16 nE0, nE1, nE2, nO0, nO1, nO2;
        GP_TRIPLES(normal, y0, nE0, nE1, nE2, nO0, nO1, nO2)
        GP_TENSOR(pEb0, pEb1, pEb2, nE0, nE1, nE2, cEb, tEb0, tEb1, tEb2, wEb)
        GP_TENSOR(pOb0, pOb1, pOb2, nO0, nO1, nO2, cOb, tOb0, tOb1, tOb2, wOb)
        GP_TRIPLES(normal, y1, nE0, nE1, nE2, nO0, nO1, nO2)
        GP_TENSOR(pEc0, pEc1, pEc2, nE0, nE1, nE2, cEc, tEc0, tEc1, tEc2, wEc)
        GP_TENSOR(pOc0, pOc1, pOc2, nO0, nO1, nO2, cOc, tOc0, tOc1, tOc2, wOc)
    }
    /* level 0 kept as t0 (-1 where w = 0) and t1, only where this item has contours */
    flag[Y * GP_NS + get_global_id(0)] = anyc;
    if (anyc && part) {
        const int N0 = W * H;
        GP_ST_PART(t01 + W * y0, wEb > 0.0f ? tEb0 : (float16)-1.0f,
                   wOb > 0.0f ? tOb0 : (float16)-1.0f)
        GP_ST_PART(t01 + N0 + W * y0, tEb1, tOb1)
        if (hy) {
            GP_ST_PART(t01 + W * y1, wEc > 0.0f ? tEc0 : (float16)-1.0f,
                       wOc > 0.0f ? tOc0 : (float16)-1.0f)
            GP_ST_PART(t01 + N0 + W * y1, tEc1, tOc1)
        }
    } else if (anyc) {
        const int N0 = W * H;
        __global float* q = t01 + W * y0 + x0;
        float16 e = wEb > 0.0f ? tEb0 : (float16)-1.0f, o = wOb > 0.0f ? tOb0 : (float16)-1.0f;
        GP_STU(q) = GP_ZIPLO(e, o); GP_STU(q + 16) = GP_ZIPHI(e, o);
        GP_STU(q + N0) = GP_ZIPLO(tEb1, tOb1); GP_STU(q + N0 + 16) = GP_ZIPHI(tEb1, tOb1);
        if (hy) {   /* an odd height's last row has no y1: its c lanes are row y0 again,
                     * with the wrong neighbours (their Sobel saw rows y0, y0, y0) */
            q = t01 + W * y1 + x0;
            e = wEc > 0.0f ? tEc0 : (float16)-1.0f; o = wOc > 0.0f ? tOc0 : (float16)-1.0f;
            GP_STU(q) = GP_ZIPLO(e, o); GP_STU(q + 16) = GP_ZIPHI(e, o);
            GP_STU(q + N0) = GP_ZIPLO(tEc1, tOc1); GP_STU(q + N0 + 16) = GP_ZIPHI(tEc1, tOc1);
        }
    }
    /* pull (h = 1): row y1 only if hy; a partial span's missing columns have weight 0 (no
     * contour) and are left out of the mean positions */
    const float my = hy ? 1.0f : 0.0f;
    wEc = my * wEc; wOc = my * wOc;
    const float16 sw = (wEb + wOb) + (wEc + wOc);
    const float16 inv = sw > 0.0f ? 1.0f / sw : GP_Z16;
    __global float* o = G + Sc * Y + X;
    GP_ST(o) = sw > 1.0f ? (float16)1.0f : sw;
    GP_ST(o + Nc) = ((wEb * tEb0 + wOb * tOb0) + (wEc * tEc0 + wOc * tOc0)) * inv;
    GP_ST(o + 2 * Nc) = ((wEb * tEb1 + wOb * tOb1) + (wEc * tEc1 + wOc * tOc1)) * inv;
    GP_ST(o + 3 * Nc) = ((wEb * tEb2 + wOb * tOb2) + (wEc * tEc2 + wOc * tOc2)) * inv;
    if (part) {
        const float16 vE = x0 + 2 * GP_L16 < W ? (float16)1.0f : GP_Z16;
        const float16 vO = x0 + 2 * GP_L16 + 1 < W ? (float16)1.0f : GP_Z16;
        const float16 cnt = (vE + vO) * (hy ? 2.0f : 1.0f);
        const float16 icn = cnt > 0.0f ? 1.0f / cnt : GP_Z16;
        GP_ST(o + 4 * Nc) = ((vE * pEb0 + vO * pOb0) + my * (vE * pEc0 + vO * pOc0)) * icn;
        GP_ST(o + 5 * Nc) = ((vE * pEb1 + vO * pOb1) + my * (vE * pEc1 + vO * pOc1)) * icn;
        GP_ST(o + 6 * Nc) = ((vE * pEb2 + vO * pOb2) + my * (vE * pEc2 + vO * pOc2)) * icn;
        return;
    }
    const float ic = hy ? 0.25f : 0.5f;
    GP_ST(o + 4 * Nc) = ((pEb0 + pOb0) + my * (pEc0 + pOc0)) * ic;
    GP_ST(o + 5 * Nc) = ((pEb1 + pOb1) + my * (pEc1 + pOc1)) * ic;
    GP_ST(o + 6 * Nc) = ((pEb2 + pOb2) + my * (pEc2 + pOc2)) * ic;
}

/* ---- level 1 -> 0 push, blend and principal eigenvector ---- */
/* scalar: the reconstructed tensor of level-0 pixel (xx, yy) (for the isotropic fallback) */
#define GP_PUSH0_AT(xx, yy, RA, RB, RC) { \
    const int P1 = (xx) >> 1, Q1 = (yy) >> 1; \
    int nx1 = ((xx) & 1) ? P1 + 1 : P1 - 1, ny1 = ((yy) & 1) ? Q1 + 1 : Q1 - 1; \
    const int inx1 = nx1 >= 0 && nx1 < Wc, iny1 = ny1 >= 0 && ny1 < Hc; \
    nx1 = inx1 ? nx1 : P1; ny1 = iny1 ? ny1 : Q1; \
    const float hx0 = inx1 ? ha : 1.0f, hx1 = inx1 ? hb : 0.0f; \
    const float hy0 = iny1 ? ha : 1.0f, hy1 = iny1 ? hb : 0.0f; \
    const int i1 = (xx) + W * (yy); \
    const float q0 = position[3 * i1], q1 = position[3 * i1 + 1], q2 = position[3 * i1 + 2]; \
    float dn = 0.0f, hsum = 0.0f, sa = 0.0f, sb = 0.0f, sc = 0.0f; \
    for (int k1 = 0; k1 < 4; ++k1) { \
        const int j1 = ((k1 & 1) ? nx1 : P1) + Sc * ((k1 & 2) ? ny1 : Q1); \
        float h1 = ((k1 & 1) ? hx1 : hx0) * ((k1 & 2) ? hy1 : hy0); \
        float e1, d2 = 0.0f; \
        e1 = q0 - G[4 * Nc + j1]; d2 = e1 * e1 + d2; \
        e1 = q1 - G[5 * Nc + j1]; d2 = e1 * e1 + d2; \
        e1 = q2 - G[6 * Nc + j1]; d2 = e1 * e1 + d2; \
        h1 = h1 / (d2 + EPS); \
        const float a1 = h1 * G[j1]; \
        dn += a1; hsum += h1; \
        sa = a1 * G[Nc + j1] + sa; sb = a1 * G[2 * Nc + j1] + sb; sc = a1 * G[3 * Nc + j1] + sc; \
    } \
    const int f1 = flag[((yy) >> 1) * GP_NS + ((xx) >> 5)]; \
    const float t0_ = f1 ? t01[i1] : -1.0f, t1_ = f1 ? t01[W * H + i1] : 0.0f; \
    const float wi1 = t0_ >= 0.0f ? wf : 0.0f; \
    float gi0 = t0_ >= 0.0f ? t0_ : 0.0f, gi1 = t1_, gi2 = t0_ >= 0.0f ? 1.0f - t0_ : 0.0f; \
    const float idn = dn > 0.0f ? 1.0f / dn : 0.0f; \
    float al1; \
    GP_ALPHA(al1, wi1, float, 0.0f) \
    float gh1; \
    gh1 = sa * idn; RA = al1 >= 1.0f ? gi0 : (al1 > 0.0f ? al1 * (gi0 - gh1) + gh1 : gh1); \
    gh1 = sb * idn; RB = al1 >= 1.0f ? gi1 : (al1 > 0.0f ? al1 * (gi1 - gh1) + gh1 : gh1); \
    gh1 = sc * idn; RC = al1 >= 1.0f ? gi2 : (al1 > 0.0f ? al1 * (gi2 - gh1) + gh1 : gh1); }

#define ANISO16(A, B, C) (((A) - (C)) * ((A) - (C)) + 4.0f * (B) * (B) > \
                          ISO * ISO * ((A) + (C)) * ((A) + (C)) + 1e-30f)

__kernel void gp_push_eigen(__global const float* G, const int Sc, const int Wc,
                            const int Hc, const int Nc, __global const float* t01,
                            __global const int* flag,
                            __global const float* position, const int W, const int H,
                            const float wf, const float ha, const float hb, const int kbits,
                            const int mode, const int top, __global float* field,
                            __global float* tensor, __global float* weight)
{
    const int x = 16 * get_global_id(0), y = get_global_id(1);
    if (x >= W || y >= H) return;
    const int i = x + W * y;
    const int nv = W - x < 16 ? W - x : 16;   /* lanes in the image (< 16: a partial span) */
    GP_PUSH_SETUP(x, y, Wc, Hc)
    {
        float16 A_, B_, C_;
        if (nv < 16) {
            float t_[48] __attribute__((aligned(64)));
            for (int l = 0; l < 16; ++l) {
                const int k = 3 * (W * y + GP_COL(x + l));
                t_[3 * l] = position[k]; t_[3 * l + 1] = position[k + 1];
                t_[3 * l + 2] = position[k + 2];
            }
            A_ = *(float16*)t_; B_ = *(float16*)(t_ + 16); C_ = *(float16*)(t_ + 32);
        } else {
            __global const float* q = position + 3 * i;
            A_ = GP_LDU(q); B_ = GP_LDU(q + 16); C_ = GP_LDU(q + 32);
        }
        const float16 p0 = GP_CH0(A_, B_, C_), p1 = GP_CH1(A_, B_, C_), p2 = GP_CH2(A_, B_, C_);
        GP_PUSH_ROW(G, Sc, Nc, Q_, hyp_, p0, p1, p2)
        GP_PUSH_ROW(G, Sc, Nc, ny_, hyn_, p0, p1, p2)
    }
    float16 wi = GP_Z16, A = GP_Z16, B = GP_Z16, C = GP_Z16;
    if (flag[(y >> 1) * GP_NS + (x >> 5)]) {
        float16 t0, t1;
        if (nv < 16) {
            float a_[16] __attribute__((aligned(64))), b_[16] __attribute__((aligned(64)));
            for (int l = 0; l < 16; ++l) {
                a_[l] = l < nv ? t01[i + l] : -1.0f;
                b_[l] = l < nv ? t01[W * H + i + l] : 0.0f;
            }
            t0 = *(float16*)a_; t1 = *(float16*)b_;
        } else {
            t0 = GP_LDU(t01 + i); t1 = GP_LDU(t01 + W * H + i);
        }
        const int16 has = t0 >= 0.0f;
        wi = has ? (float16)wf : GP_Z16;
        A = has ? t0 : GP_Z16; B = t1; C = has ? 1.0f - t0 : GP_Z16;
    }
    float16 wn;
    GP_BLEND(wi, A, B, C, wn)
    if (mode) {   /* the reconstructed tensor (H, W, 3) and weight instead of the field */
        float ta[16] __attribute__((aligned(64))), tb[16] __attribute__((aligned(64)));
        float tc[16] __attribute__((aligned(64))), tw[16] __attribute__((aligned(64)));
        *(float16*)ta = A; *(float16*)tb = B; *(float16*)tc = C; *(float16*)tw = wn;
        for (int l = 0; l < nv; ++l) {
            tensor[3 * (i + l)] = ta[l]; tensor[3 * (i + l) + 1] = tb[l];
            tensor[3 * (i + l) + 2] = tc[l]; weight[i + l] = tw[l];
        }
        return;
    }
    const int16 ok = ANISO16(A, B, C);
    const float16 d = A - C;
    const float16 r = VV_SQRT16(d * d + 4.0f * B * B);
    const float16 sb = B < 0.0f ? (float16)-1.0f : (float16)1.0f;
    const int16 dpos = d >= 0.0f;
    float16 ex = dpos ? d + r : 2.0f * B * sb;
    float16 ey = dpos ? 2.0f * B : (r - d) * sb;
    const float16 l2 = ex * ex + ey * ey;
    const int16 good = ok & (l2 > 1e-30f);
    const float16 inv = good ? 1.0f / VV_SQRT16(good ? l2 : (float16)1.0f) : GP_Z16;
    ex = good ? ex * inv : (float16)1.0f;
    ey = good ? ey * inv : GP_Z16;
    const int8 v8 = ok.lo & ok.hi;
    const int4 v4 = v8.lo & v8.hi;
    const int2 v2 = v4.lo & v4.hi;
    /* rare: isotropic lanes take the first anisotropic neighbour; no data anywhere (top
     * weight 0): every tensor is 0 and every pixel keeps the default */
    if (!(v2.x & v2.y) && G[top] > 0.0f) {
        float fx[16] __attribute__((aligned(64))), fy[16] __attribute__((aligned(64)));
        int fo[16] __attribute__((aligned(64)));
        *(float16*)fx = ex; *(float16*)fy = ey; *(int16*)fo = ok;
        for (int l = 0; l < nv; ++l) {
            if (fo[l]) continue;
            const int xx = x + l;
            for (int nbr = 0; nbr < 4; ++nbr) {
                const int xn = nbr == 0 ? xx - 1 : (nbr == 1 ? xx + 1 : xx);
                const int yn = nbr == 2 ? y - 1 : (nbr == 3 ? y + 1 : y);
                if (xn < 0 || xn >= W || yn < 0 || yn >= H) continue;
                float a2, b2, c2;
                GP_PUSH0_AT(xn, yn, a2, b2, c2)
                if (!ANISO(a2, b2, c2)) continue;
                float e0, e1;
                EIG_DIR(a2, b2, c2, e0, e1)
                const float n2 = e0 * e0 + e1 * e1;
                if (n2 > 1e-30f) {
                    const float iv = 1.0f / VV_SQRT1(n2);
                    fx[l] = e0 * iv; fy[l] = e1 * iv;
                } else {
                    fx[l] = 1.0f; fy[l] = 0.0f;
                }
                break;
            }
        }
        ex = *(float16*)fx; ey = *(float16*)fy;
    }
#if ROTATE
    const float16 fxo = -ey, fyo = ex;
#else
    const float16 fxo = ex, fyo = ey;
#endif
    if (nv < 16) {
        float ox[16] __attribute__((aligned(64))), oy[16] __attribute__((aligned(64)));
        *(float16*)ox = fxo; *(float16*)oy = fyo;
        for (int l = 0; l < nv; ++l) { field[2 * (i + l)] = ox[l]; field[2 * (i + l) + 1] = oy[l]; }
        return;
    }
    GP_STU(field + 2 * i) = GP_ZIPLO(fxo, fyo);   /* non-temporal stores: no gain measured */
    GP_STU(field + 2 * i + 16) = GP_ZIPHI(fxo, fyo);
}
