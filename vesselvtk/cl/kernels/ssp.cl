/* ssp.cl -- screen-space periodic parameterization (S5) of the seed paper (Lichtenberg et al.,
 * VCBM 2019, sections 3.6-3.7), a screen-space version of the local stripe optimisation of
 * LSHL18 (Lichtenberg, Smit, Hansen, Lawonn 2018) with Knoeppel et al. 2015's sign-aware
 * transport. Equations and schedule: vesselvtk/render/ssp.py, whose numpy float64 reference
 * (ssp_reference) is the oracle of these kernels.
 *
 * Vectorised for PoCL's CPU device: every work-item computes 16 pixels of a row as the lanes of
 * float16 vectors (explicit vectors are what PoCL vectorises; built-ins are out-of-line calls
 * there, so only operators, ternaries, swizzles, clang built-ins and macros are used).
 *
 * Layout, per pyramid level of W x H pixels: planar (structure of arrays). Rows have a pitch
 * PW = W rounded up to 32; a plane holds PW * H floats, planes of a buffer are PS floats apart
 * (PS = PW * H + 32) and start 16 floats into the buffer, so a plane has 16 zero floats before
 * and after it (the x - 1 / x + 16 loads of the border lanes read zeros). Padding lanes are
 * always stored as 0, and 0 is neutral in every sum (weights and phases are 0 there).
 *   G  10 planes  p.x p.y p.z m  z.x z.y z.z  y.x y.y y.z
 *      position, foreground fraction m (box-mean pull), unit tangents z (U) and y (V;
 *      y = n x z for the surface lift)
 *   S   4 planes  U.re U.im V.re V.im: the phases as unit complex numbers
 *   EA 12 planes  rotations e^{i omega} of the +x and +y edges (cUx sUx cUy sUy cVx sVx cVy sVy)
 *                 then the signed weights sigma |<f_i, f_j>| / (|p_i - p_j|^2 + EPS) of those
 *                 edges (Ux Uy Vx Vy); 0 for an edge leaving the image
 *   R   5 planes  reprojected / pulled phases (4) and their weight Rw
 *   ACT one int a span (16 pixels of a row; rows NA_OF(PW) ints apart) of a culled level: bit 0
 *       set where
 *       some pixel of the span lies within the level's margin of a foreground pixel (m > 0;
 *       span_active); at level 0 bits 1 and 2 are bit 0 of the two previous frames. With
 *       CULL != 0 the solver kernels compute active spans only. Inactive ones hold what
 *       their readers need: Rw = 0 (reproject, pull_phase), U = V = 1/2 (finish) and at
 *       level 0 (CULL = 2) psi = 0 (push), the "no phase" mark the next frame's reproject
 *       rejects; edges between an active and an inactive span get weight 0 (edges), so the
 *       active pixels form a closed domain whose solve reads no inactive phase, and the push
 *       of an active pixel reads active coarse pixels only (the margins grow by level, see
 *       ScreenSpaceParameterization.set_cull).
 * Edge (i, j = i + x or i + y): omega = nu <zbar, p_j - p_i>, zbar = normalize(f_i + sigma f_j).
 *   target at j from i:  t = psi_i e^{i omega}, conjugated when sigma < 0
 *   target at i from j:  t = psi_j' e^{-i omega}, psi_j' = conj(psi_j) when sigma < 0
 * Receiving weight h = m'_sender |A| (Eq. 10), m' = max(m, MBG).
 * The sine and cosine are an inline polynomial (half angle, Taylor to degree 9/10, then doubled;
 * error < 4e-6), needed once per level for the edges and in the push, never in the iterations.
 * Run-time scalars of the solver kernels: NU (radians per world unit, 2 pi / period), EPS (of
 * Eq. 10, world units squared) and MBG (floor of m, so the reconstructed background joins in).
 */

typedef float f16u __attribute__((ext_vector_type(16), aligned(4)));
typedef int i16u __attribute__((ext_vector_type(16), aligned(4)));

#define PL(b, k, PS) ((b) + 16 + (k) * (PS))
#define LD(p, i) (*(__global const f16u*)((p) + (i)))
#define ST(p, i, v) (*(__global float16*)((p) + (i)) = (v))
/* the tangent frame z (planes 4-6) and y (7-9) of the geometry G at i, 0 where invalid */
#define ST_FRAME(G_, PS_, i_, valid_) do {                                             \
    ST(PL(G_, 4, PS_), i_, (valid_) ? zx : 0.0f);                                     \
    ST(PL(G_, 5, PS_), i_, (valid_) ? zy : 0.0f);                                     \
    ST(PL(G_, 6, PS_), i_, (valid_) ? zz : 0.0f);                                     \
    ST(PL(G_, 7, PS_), i_, (valid_) ? yx : 0.0f);                                     \
    ST(PL(G_, 8, PS_), i_, (valid_) ? yy : 0.0f);                                     \
    ST(PL(G_, 9, PS_), i_, (valid_) ? yz : 0.0f); } while (0)
#define LANES ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define F16(v) ((float16)(v))

/* 1 / sqrt(x) for normal x > 0: bit-trick seed (1.8e-3 relative) and Newton steps (one:
 * 5e-6, two: float rounding); plain arithmetic, so it vectorises (a root per lane,
 * __builtin_sqrtf on each of 16 lanes, does not) */
#define RSQRT16_1(x) ({ const float16 _rx = (x);                                            \
    const float16 _ry = as_float16((int16)(0x5f375a86) - (as_int16(_rx) >> 1));             \
    _ry * (1.5f - 0.5f * _rx * _ry * _ry); })
#define RSQRT16_2(x) ({ const float16 _sx = (x); const float16 _sy = RSQRT16_1(_sx);         \
    _sy * (1.5f - 0.5f * _sx * _sy * _sy); })
#define ABS16(v) ((v) < 0.0f ? -(v) : (v))
#define D3(ax, ay, az, bx, by, bz) ((ax) * (bx) + (ay) * (by) + (az) * (bz))
#define INV_TWO_PI 0.15915494309189535f
#define TWO_PI 6.283185307179586f
#define MPRIME(m) ((m) > MBG ? (m) : F16(MBG))
#define RND16(v) __builtin_convertvector(__builtin_convertvector(                             \
    (v) + ((v) < 0.0f ? F16(-0.5f) : F16(0.5f)), int16), float16)

#define SINCOS(w, s, c) {                                                                   \
    const float16 _w = (w);                                                                 \
    const float16 _k = RND16(_w * INV_TWO_PI);                                              \
    const float16 _r = (_w - _k * TWO_PI) * 0.5f;                                           \
    const float16 _r2 = _r * _r;                                                            \
    const float16 _s = _r * (1.0f + _r2 * (-0.16666667f + _r2 * (0.008333333f              \
                     + _r2 * (-1.984127e-4f + _r2 * 2.7557319e-6f))));                      \
    const float16 _c = 1.0f + _r2 * (-0.5f + _r2 * (0.041666668f + _r2 * (-0.0013888889f   \
                     + _r2 * (2.4801587e-5f + _r2 * -2.7557319e-7f))));                     \
    (s) = 2.0f * _s * _c; (c) = _c * _c - _s * _s; }

/* atan2 by octant reduction and a degree-7 odd polynomial (error < 1.2e-5 rad) */
#define ATAN2(r, yy, xx) {                                                                  \
    const float16 _ax = ABS16(xx), _ay = ABS16(yy);                                         \
    const float16 _mx = _ax > _ay ? _ax : _ay, _mn = _ax > _ay ? _ay : _ax;                 \
    const float16 _a = _mx > 0.0f ? _mn / (_mx > 0.0f ? _mx : F16(1.0f)) : F16(0.0f);       \
    const float16 _s = _a * _a;                                                             \
    float16 _r = ((-0.0464964749f * _s + 0.15931422f) * _s - 0.327622764f) * _s * _a + _a;  \
    _r = _ay > _ax ? 1.57079637f - _r : _r;                                                 \
    _r = (xx) < 0.0f ? 3.14159274f - _r : _r;                                               \
    (r) = (yy) < 0.0f ? -_r : _r; }

/* omega = nu <zbar, d> and sigma, s = <f_i, f_j> for directions (a*) = f_i, (b*) = f_j */
#define OMEGA(om, sg, s, ax, ay, az, bx, by, bz, dx, dy, dz) {                              \
    (s) = D3(ax, ay, az, bx, by, bz); (sg) = (s) < 0.0f ? F16(-1.0f) : F16(1.0f);           \
    const float16 _zx = (ax) + (sg) * (bx), _zy = (ay) + (sg) * (by), _zz = (az) + (sg) * (bz); \
    const float16 _n2 = D3(_zx, _zy, _zz, _zx, _zy, _zz);                                   \
    const float16 _ok = _n2 > 1e-12f ? F16(1.0f) : F16(0.0f);                               \
    const float16 _inv = RSQRT16_2(_n2 > 1e-12f ? _n2 : F16(1.0f));                     \
    (om) = _n2 > 1e-12f ? NU * D3(_zx, _zy, _zz, dx, dy, dz) * _inv                         \
                        : NU * D3(ax, ay, az, dx, dy, dz); }

/* (ar, ai) += h psi_j' e^{i nu <zbar, p_i - p_j>}; f_i = (a*), f_j = (b*), d = p_i - p_j */
#define ACC(ar, ai, ax, ay, az, bx, by, bz, dx, dy, dz, d2, qr, qi, wj) {                   \
    float16 _om, _sg, _s, _sn, _cs;                                                         \
    OMEGA(_om, _sg, _s, ax, ay, az, bx, by, bz, dx, dy, dz);                                \
    SINCOS(_om, _sn, _cs);                                                                  \
    const float16 _h = (wj) * ABS16(_s) / ((d2) + EPS);                                     \
    const float16 _qi = _sg * (qi);                                                         \
    (ar) += _h * ((qr) * _cs - _qi * _sn);                                                  \
    (ai) += _h * ((qr) * _sn + _qi * _cs); }

#define NORMALIZE_INTO(outr, outi, ar, ai, keepr, keepi) {                                 \
    const float16 _n2 = (ar) * (ar) + (ai) * (ai);                                          \
    const float16 _inv = RSQRT16_1(_n2 > 1e-30f ? _n2 : F16(1.0f));                          \
    (outr) = _n2 > 1e-30f ? (ar) * _inv : (keepr);                                          \
    (outi) = _n2 > 1e-30f ? (ai) * _inv : (keepi); }

/* unit tangent t from d and the unit normal n (falls back to any tangent) */
#define TANGENT(tx, ty, tz, dx, dy, dz, nx, ny, nz) {                                       \
    const float16 _dn = D3(dx, dy, dz, nx, ny, nz);                                         \
    float16 _x = (dx) - _dn * (nx), _y = (dy) - _dn * (ny), _z = (dz) - _dn * (nz);         \
    const float16 _l2 = D3(_x, _y, _z, _x, _y, _z);                                         \
    const int16 _bad = !(_l2 > 1e-20f);                                                     \
    const int16 _sm = ABS16(nx) < 0.9f;                                                     \
    const float16 _axx = _sm ? F16(0.0f) : (nz), _ayy = _sm ? -(nz) : F16(0.0f),            \
                  _azz = _sm ? (ny) : -(nx);                                                \
    const float16 _la = D3(_axx, _ayy, _azz, _axx, _ayy, _azz);                             \
    const int16 _bad2 = !(_la > 1e-20f);                                                    \
    _x = _bad ? (_bad2 ? F16(1.0f) : _axx) : _x;                                            \
    _y = _bad ? (_bad2 ? F16(0.0f) : _ayy) : _y;                                            \
    _z = _bad ? (_bad2 ? F16(0.0f) : _azz) : _z;                                            \
    const float16 _l = D3(_x, _y, _z, _x, _y, _z);                                          \
    const float16 _inv = RSQRT16_2(_l);                                                 \
    (tx) = _x * _inv; (ty) = _y * _inv; (tz) = _z * _inv; }

#define CROSS(ox, oy, oz, ax, ay, az, bx, by, bz) {                                         \
    (ox) = (ay) * (bz) - (az) * (by); (oy) = (az) * (bx) - (ax) * (bz);                     \
    (oz) = (ax) * (by) - (ay) * (bx); }

/* even / odd lanes of the 32 consecutive floats a, b (children of 16 coarse pixels) */
#define EVEN(a, b) ((float16)((a).even, (b).even))
#define ODD(a, b) ((float16)((a).odd, (b).odd))
/* 16 fine lanes from 16 consecutive coarse floats c starting at the parent of lane 0:
 * the parent of each lane, and its A+ neighbour along x (cm = the same loaded one float
 * earlier): even lanes take parent - 1, odd lanes parent + 1 */
#define DUP(c) ((float16)((c).s0, (c).s0, (c).s1, (c).s1, (c).s2, (c).s2, (c).s3, (c).s3,      \
                          (c).s4, (c).s4, (c).s5, (c).s5, (c).s6, (c).s6, (c).s7, (c).s7))
#define NBX(cm, c) ((float16)((cm).s0, (c).s1, (cm).s1, (c).s2, (cm).s2, (c).s3, (cm).s3,     \
                    (c).s4, (cm).s4, (c).s5, (cm).s5, (c).s6, (cm).s6, (c).s7, (cm).s7, (c).s8))

/* span activity: ACT of the span of x0 (a multiple of 16) in row y; 1 when not culling */
#define NA_OF(PW) ((((PW) >> 4) + 15) & ~15)   /* ints a row of ACT and FL */
#define SPAN_ACTIVE(x0, y) (!CULL || (ACT[((x0) >> 4) + NA_OF(PW) * (y)] & 1))
/* culled level 0: the span was solved in one of the two previous frames (ACT bits 1, 2) */
#define SPAN_WAS(x0, y) (ACT[((x0) >> 4) + NA_OF(PW) * (y)] & 6)
/* any lane of an int16 (comparison results) */
#define MIN16(v) ({ const int16 _v = (v); const int8 _a = _v.lo < _v.hi ? _v.lo : _v.hi; \
    const int4 _b = _a.lo < _a.hi ? _a.lo : _a.hi; const int2 _c = _b.lo < _b.hi ? _b.lo : _b.hi; \
    _c.s0 < _c.s1 ? _c.s0 : _c.s1; })
#define MAX16(v) ({ const int16 _v = (v); const int8 _a = _v.lo > _v.hi ? _v.lo : _v.hi; \
    const int4 _b = _a.lo > _a.hi ? _a.lo : _a.hi; const int2 _c = _b.lo > _b.hi ? _b.lo : _b.hi; \
    _c.s0 > _c.s1 ? _c.s0 : _c.s1; })
/* FL of a span whose foreground lanes are fg (int16 of comparisons), columns c: the first
 * foreground column in the low 16 bits (65535: none), the last one in the high bits */
#define FL_OF(fg, c) (MIN16((fg) ? (c) : (int16)(65535)) | (MAX16((fg) ? (c) : (int16)(0)) << 16))
#define ANY16(v) ({ const int16 _v = (v); const int8 _a = _v.lo | _v.hi;                   \
    const int4 _b = _a.lo | _a.hi; const int2 _c = _b.lo | _b.hi; (_c.s0 | _c.s1) != 0; })

#define GATHER(out, plane, idx) {                                                           \
    union { float a[16]; float16 v; } _u; union { int a[16]; int16 v; } _j; _j.v = (idx);   \
    for (int _l = 0; _l < 16; ++_l) _u.a[_l] = (plane)[_j.a[_l]];                           \
    (out) = _u.v; }

/* x, y, z of 16 consecutive AoS float3 (48 floats a | b | c) by two constant shuffles each */
#define DEINT3(vx, vy, vz, a, b, c) {                                                       \
    const float16 _tx = __builtin_shufflevector(a, b, 0, 3, 6, 9, 12, 15, 18, 21, 24, 27,     \
                                                30, 0, 0, 0, 0, 0);                        \
    (vx) = __builtin_shufflevector(_tx, c, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 17, 20, 23, 26, 29); \
    const float16 _ty = __builtin_shufflevector(a, b, 1, 4, 7, 10, 13, 16, 19, 22, 25, 28,    \
                                                31, 0, 0, 0, 0, 0);                        \
    (vy) = __builtin_shufflevector(_ty, c, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 18, 21, 24, 27, 30); \
    const float16 _tz = __builtin_shufflevector(a, b, 2, 5, 8, 11, 14, 17, 20, 23, 26, 29,    \
                                                0, 0, 0, 0, 0, 0);                         \
    (vz) = __builtin_shufflevector(_tz, c, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 19, 22, 25, 28, 31); }

/* AoS inputs (pitch W) into the level-0 planes: G p (0..2) and m (3) (lift reads the normal
 * and the guide itself). Full vectors: contiguous loads and shuffles; the last partial vector
 * of a row: scalar gathers. CULL: also the span's FL (the first and last foreground column,
 * FL_OF) for span_active. */
__kernel void load_inputs(__global const float* pos, __global const float* mask,
                          const int W, const int H, const int PW, const int PS,
                          __global float* G, __global int* FL, const int CULL)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    const int16 cols = x0 + LANES;
    if (x0 + 16 <= W) {
        const int k = x0 + W * y;
        float16 vx, vy, vz;
        DEINT3(vx, vy, vz, LD(pos, 3 * k), LD(pos, 3 * k + 16), LD(pos, 3 * k + 32));
        ST(PL(G, 0, PS), i, vx); ST(PL(G, 1, PS), i, vy); ST(PL(G, 2, PS), i, vz);
        const float16 m = LD(mask, k);
        ST(PL(G, 3, PS), i, m > 0.5f ? F16(1.0f) : F16(0.0f));
        if (CULL) FL[16 + (x0 >> 4) + NA_OF(PW) * y] = FL_OF(m > 0.5f, cols);
        return;
    }
    const int16 xv = x0 + LANES;
    const int16 valid = xv < W;
    const int16 k = (valid ? xv : (int16)(W - 1)) + W * y;
    float16 v;
    GATHER(v, pos, 3 * k); ST(PL(G, 0, PS), i, valid ? v : 0.0f);
    GATHER(v, pos, 3 * k + 1); ST(PL(G, 1, PS), i, valid ? v : 0.0f);
    GATHER(v, pos, 3 * k + 2); ST(PL(G, 2, PS), i, valid ? v : 0.0f);
    GATHER(v, mask, k); ST(PL(G, 3, PS), i, valid && v > 0.5f ? F16(1.0f) : F16(0.0f));
    if (CULL) FL[16 + (x0 >> 4) + NA_OF(PW) * y] = FL_OF(valid && v > 0.5f, cols);
}

/* Level 0: Z, Y from the positions in G and the normal and guide inputs. The 2D guide
 * (gx, gy) (x right, y up = rows) becomes the world displacement d = gx dp/dx + gy dp/dy
 * (one-sided difference of the smaller length on each axis, so silhouettes do not leak),
 * projected into the tangent plane. */
__kernel void lift(__global const float* nrm, __global const float* guide,
                   const int W, const int H, const int PW, const int PS, __global float* G)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    const int16 xv = x0 + LANES;
    const int16 valid = xv < W;
    __global const float* px = PL(G, 0, PS);
    __global const float* py = PL(G, 1, PS);
    __global const float* pz = PL(G, 2, PS);
    const float16 cx = LD(px, i), cy = LD(py, i), cz = LD(pz, i);
    /* the normal and the guide from the AoS inputs (pitch W), as load_inputs the positions */
    float16 nx, ny, nz, gx, gy;
    if (x0 + 16 <= W) {
        const int k = x0 + W * y;
        DEINT3(nx, ny, nz, LD(nrm, 3 * k), LD(nrm, 3 * k + 16), LD(nrm, 3 * k + 32));
        const float16 g0 = LD(guide, 2 * k), g1 = LD(guide, 2 * k + 16);
        gx = EVEN(g0, g1); gy = ODD(g0, g1);
    } else {
        const int16 k = (valid ? xv : (int16)(W - 1)) + W * y;
        GATHER(nx, nrm, 3 * k); GATHER(ny, nrm, 3 * k + 1); GATHER(nz, nrm, 3 * k + 2);
        GATHER(gx, guide, 2 * k); GATHER(gy, guide, 2 * k + 1);
    }
    const float16 nl2 = D3(nx, ny, nz, nx, ny, nz);
    const float16 ninv = RSQRT16_2(nl2 > 1e-20f ? nl2 : F16(1.0f));
    nx = nl2 > 1e-20f ? nx * ninv : F16(0.0f);
    ny = nl2 > 1e-20f ? ny * ninv : F16(0.0f);
    nz = nl2 > 1e-20f ? nz * ninv : F16(1.0f);
    const int16 hr = xv + 1 < W, hl = xv > 0;
    const float16 rx = LD(px, i + 1) - cx, ry = LD(py, i + 1) - cy, rz = LD(pz, i + 1) - cz;
    const float16 lx = cx - LD(px, i - 1), ly = cy - LD(py, i - 1), lz = cz - LD(pz, i - 1);
    const float16 lr = hr ? D3(rx, ry, rz, rx, ry, rz) : F16(3.0e38f);
    const float16 ll = hl ? D3(lx, ly, lz, lx, ly, lz) : F16(3.0e38f);
    const int16 ur = lr <= ll;
    const float16 zr = 0.0f;
    const float16 dxx = ur ? (hr ? rx : zr) : lx, dxy = ur ? (hr ? ry : zr) : ly,
                  dxz = ur ? (hr ? rz : zr) : lz;
    float16 dyx = 0.0f, dyy = 0.0f, dyz = 0.0f;
    {
        const int yu = y + 1 < H, yd = y > 0;
        const int iu = yu ? i + PW : i, id = yd ? i - PW : i;
        const float16 ux = LD(px, iu) - cx, uy = LD(py, iu) - cy, uz = LD(pz, iu) - cz;
        const float16 bx = cx - LD(px, id), by = cy - LD(py, id), bz = cz - LD(pz, id);
        const float16 su = yu ? D3(ux, uy, uz, ux, uy, uz) : F16(3.0e38f);
        const float16 sb = yd ? D3(bx, by, bz, bx, by, bz) : F16(3.0e38f);
        const int16 uu = su <= sb;
        dyx = uu ? ux : bx; dyy = uu ? uy : by; dyz = uu ? uz : bz;
    }
    float16 zx, zy, zz, yx, yy, yz;
#ifdef VV_LIFT_SURFACE
    const float16 dx = gx * dxx + gy * dyx, dy = gx * dxy + gy * dyy, dz = gx * dxz + gy * dyz;
    TANGENT(zx, zy, zz, dx, dy, dz, nx, ny, nz);
    CROSS(yx, yy, yz, nx, ny, nz, zx, zy, zz);
#else
    /* "screen" lift, one for each field: Z = tangent(-gy dp/dx + gx dp/dy) x n (the guide's
     * perpendicular lifted, turned by -90 degrees), so that <Z, dp/dx> : <Z, dp/dy> = gx : gy
     * and the screen gradient of U is parallel to the guide on foreshortened surfaces too;
     * Y = n x tangent(gx dp/dx + gy dp/dy) (the guide lifted, turned by +90 degrees), so
     * that the screen gradient of V is parallel to the guide's normal. Z and Y are orthogonal
     * only where dp/dx, dp/dy are (then Y = n x Z as in the surface lift). */
    const float16 ax = gx * dyx - gy * dxx, ay = gx * dyy - gy * dxy, az = gx * dyz - gy * dxz;
    float16 tx, ty, tz;
    TANGENT(tx, ty, tz, ax, ay, az, nx, ny, nz);
    CROSS(zx, zy, zz, tx, ty, tz, nx, ny, nz);
    const float16 bx = gx * dxx + gy * dyx, by = gx * dxy + gy * dyy, bz = gx * dxz + gy * dyz;
    TANGENT(tx, ty, tz, bx, by, bz, nx, ny, nz);
    CROSS(yx, yy, yz, nx, ny, nz, tx, ty, tz);
#endif
    ST_FRAME(G, PS, i, valid);
}

/* pull_geom: the weighted sum c_j P_j of the four children's vectors P (z or y: the
 * variables P##x0 ... P##z3), each signed to agree with the first child's */
#define ALIGNED_SUM(P, OX, OY, OZ) do {                                                 \
    const float16 a1_ = D3(P##x1, P##y1, P##z1, P##x0, P##y0, P##z0) < 0.0f ? -c1 : c1;  \
    const float16 a2_ = D3(P##x2, P##y2, P##z2, P##x0, P##y0, P##z0) < 0.0f ? -c2 : c2;  \
    const float16 a3_ = D3(P##x3, P##y3, P##z3, P##x0, P##y0, P##z0) < 0.0f ? -c3 : c3;  \
    OX = (c0 * P##x0 + a1_ * P##x1) + (a2_ * P##x2 + a3_ * P##x3);                      \
    OY = (c0 * P##y0 + a1_ * P##y1) + (a2_ * P##y2 + a3_ * P##y3);                      \
    OZ = (c0 * P##z0 + a1_ * P##z1) + (a2_ * P##z2 + a3_ * P##z3); } while (0)

/* Coarse geometry from the in-image children: c_j = m_j + 1e-3; p = sum c p / sum c;
 * n = normalize(sum c n_j) with n_j = z_j x y_j; z = tangent(sum c sigma_j z_j) with
 * sigma_j = sign <z_j, z_first>; y = n x z (surface lift) or, as z, y = tangent(sum c
 * sigma'_j y_j) with sigma'_j = sign <y_j, y_first> (screen lift: y is not n x z there);
 * m = plain mean of m_j. CULL: also the coarse span's FL (as load_inputs). */
#define CHILD4(k, v0, v1, v2, v3) {                                                        \
    __global const float* _p = PL(Gf, k, PSf);                                              \
    const float16 _a = LD(_p, r0), _b = LD(_p, r0 + 16), _c = LD(_p, r1), _d = LD(_p, r1 + 16); \
    (v0) = EVEN(_a, _b); (v1) = ODD(_a, _b); (v2) = EVEN(_c, _d); (v3) = ODD(_c, _d); }

__kernel void pull_geom(__global const float* Gf, const int Wf, const int Hf, const int PWf,
                        const int PSf, __global float* Gc, const int Wc, const int PWc,
                        const int PSc, __global int* FL, const int CULL)
{
    const int X0 = 16 * get_global_id(0), Yc = get_global_id(1);
    if (X0 >= PWc || 2 * Yc >= Hf) return;
    const int o = X0 + PWc * Yc;
    const int16 Xv = X0 + LANES;
    const int16 valid = Xv < Wc;
    const int y0 = 2 * Yc, hy = y0 + 1 < Hf;
    const int r0 = 2 * X0 + PWf * y0, r1 = hy ? r0 + PWf : r0;
    const float16 e1 = 2 * Xv + 1 < Wf ? F16(1.0f) : F16(0.0f);
    const float16 e2 = F16(hy ? 1.0f : 0.0f), e3 = e1 * e2;
    float16 m0, m1, m2, m3;
    CHILD4(3, m0, m1, m2, m3);
    const float16 c0 = m0 + 1e-3f, c1 = e1 * (m1 + 1e-3f), c2 = e2 * (m2 + 1e-3f),
                  c3 = e3 * (m3 + 1e-3f);
    const float16 cinv = 1.0f / ((c0 + c1) + (c2 + c3));
    float16 a0, a1, a2, a3;
    #pragma unroll
    for (int k = 0; k < 3; ++k) {
        CHILD4(k, a0, a1, a2, a3);
        const float16 p = ((c0 * a0 + c1 * a1) + (c2 * a2 + c3 * a3)) * cinv;
        ST(PL(Gc, k, PSc), o, valid ? p : 0.0f);
    }
    const float16 m = ((m0 + e1 * m1) + (e2 * m2 + e3 * m3)) / (1.0f + e1 + e2 + e3);
    ST(PL(Gc, 3, PSc), o, valid ? m : 0.0f);
    if (CULL) FL[16 + (X0 >> 4) + NA_OF(PWc) * Yc] = FL_OF(valid && m > 0.0f, Xv);
    float16 zx0, zx1, zx2, zx3, zy0, zy1, zy2, zy3, zz0, zz1, zz2, zz3;
    float16 yx0, yx1, yx2, yx3, yy0, yy1, yy2, yy3, yz0, yz1, yz2, yz3;
    CHILD4(4, zx0, zx1, zx2, zx3); CHILD4(5, zy0, zy1, zy2, zy3); CHILD4(6, zz0, zz1, zz2, zz3);
    CHILD4(7, yx0, yx1, yx2, yx3); CHILD4(8, yy0, yy1, yy2, yy3); CHILD4(9, yz0, yz1, yz2, yz3);
    float16 n0x, n0y, n0z, n1x, n1y, n1z, n2x, n2y, n2z, n3x, n3y, n3z;
    CROSS(n0x, n0y, n0z, zx0, zy0, zz0, yx0, yy0, yz0);
    CROSS(n1x, n1y, n1z, zx1, zy1, zz1, yx1, yy1, yz1);
    CROSS(n2x, n2y, n2z, zx2, zy2, zz2, yx2, yy2, yz2);
    CROSS(n3x, n3y, n3z, zx3, zy3, zz3, yx3, yy3, yz3);
    float16 nx = (c0 * n0x + c1 * n1x) + (c2 * n2x + c3 * n3x);
    float16 ny = (c0 * n0y + c1 * n1y) + (c2 * n2y + c3 * n3y);
    float16 nz = (c0 * n0z + c1 * n1z) + (c2 * n2z + c3 * n3z);
    const float16 nl2 = D3(nx, ny, nz, nx, ny, nz);
    const float16 ninv = RSQRT16_2(nl2 > 1e-20f ? nl2 : F16(1.0f));
    nx = nl2 > 1e-20f ? nx * ninv : n0x;
    ny = nl2 > 1e-20f ? ny * ninv : n0y;
    nz = nl2 > 1e-20f ? nz * ninv : n0z;
    float16 sx, sy, sz;
    ALIGNED_SUM(z, sx, sy, sz);
    float16 zx, zy, zz, yx, yy, yz;
    TANGENT(zx, zy, zz, sx, sy, sz, nx, ny, nz);
#ifdef VV_LIFT_SURFACE
    CROSS(yx, yy, yz, nx, ny, nz, zx, zy, zz);
#else
    {
        float16 ux, uy, uz;
        ALIGNED_SUM(y, ux, uy, uz);
        TANGENT(yx, yy, yz, ux, uy, uz, nx, ny, nz);
    }
#endif
    ST_FRAME(Gc, PSc, o, valid);
}

/* Culling (one work-item 16 columns sx0 .. sx0 + 15 of spans of a level, as the lanes):
 * ACT = 1 where a pixel with m > 0 lies within R pixels (Chebyshev; R: the level's margin in
 * its own pixels) of a pixel of the span: a running count over the rows y - R .. y + R of the
 * row test "a foreground column of the row within x0 - R .. x0 + 15 + R", which reads the FL
 * (first and last foreground column) of the spans within R columns. FL and ACT rows are NA
 * ints apart (the spans of a row rounded up to 16); FL has 16 ints of padding before and
 * after. HIST (level 0): bits 1 and 2 of ACT keep bit 0 of the two previous frames (push
 * and finish write an inactive span's marks only where one of them solved it). */
#define ROW_HIT(y) ({ int16 _h = (int16)(0);                                                \
    for (int _k = -K; _k <= K; ++_k) {                                                      \
        const int16 _t = sx + _k;                                                           \
        const int16 _f = *(__global const i16u*)(FL + 16 + sx0 + _k + NA * (y));            \
        _h |= (_t >= 0) & (_t < NS) & ((_f & 0xffff) <= hi) & ((_f >> 16) >= lo); }         \
    _h & 1; })
__kernel void span_active(__global const int* FL, const int H, const int NS, const int NA,
                          const int R, __global int* ACT, const int HIST)
{
    const int sx0 = 16 * get_global_id(0), K = (R + 15) >> 4;
    const int16 sx = sx0 + LANES;
    const int16 lo = 16 * sx - R, hi = 16 * sx + 15 + R;
    int16 cnt = (int16)(0);
    for (int y = 0; y < R && y < H; ++y) cnt += ROW_HIT(y);
    for (int y = 0; y < H; ++y) {
        if (y + R < H) cnt += ROW_HIT(y + R);
        if (y - R - 1 >= 0) cnt -= ROW_HIT(y - R - 1);
        __global int16* o = (__global int16*)(ACT + sx0 + NA * y);
        const int16 a = (cnt > 0) & 1;
        *o = HIST ? a | ((*o << 1) & 6) : a;
    }
}

/* Per-level edge data (constant during the iterations): rotations and signed weights.
 * Culling: an inactive span writes nothing; an active one gives weight 0 to its edges into
 * inactive spans: its last lane's +x edge when the span to its right is inactive, its +y
 * edges when the span above is, and it stores weight 0 on the +x edge of the last lane of an
 * inactive span to its left and on the +y edges of an inactive span below (only this span
 * writes there). The stale data of inactive spans is finite and only read times weight 0 (or
 * by red-black lanes that keep their value). */
__kernel void edges(__global const float* G, const int W, const int H, const int PW,
                    const int PS, __global float* EA, const float NU, const float EPS,
                    const float MBG, __global const int* ACT, const int CULL)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    if (!SPAN_ACTIVE(x0, y)) return;
    if (CULL) {
        if (x0 > 0 && !SPAN_ACTIVE(x0 - 16, y)) {
            PL(EA, 8, PS)[i - 1] = 0.0f; PL(EA, 10, PS)[i - 1] = 0.0f;
        }
        if (y > 0 && !SPAN_ACTIVE(x0, y - 1)) {
            ST(PL(EA, 9, PS), i - PW, F16(0.0f)); ST(PL(EA, 11, PS), i - PW, F16(0.0f));
        }
    }
    const int16 xv = x0 + LANES;
    const int16 valid = xv < W;
    const int Wx = x0 + 16 < PW && !SPAN_ACTIVE(x0 + 16, y) ? x0 + 16 : W;
    const int16 hx = xv + 1 < (Wx < W ? Wx : W);
    const int hy = y + 1 < H && SPAN_ACTIVE(x0, y + 1);
    const int jy = hy ? i + PW : i;
    __global const float* g0 = PL(G, 0, PS);
    const float16 px = LD(g0, i), py = LD(PL(G, 1, PS), i), pz = LD(PL(G, 2, PS), i);
    float16 f[6], fx[6], fy[6];
    #pragma unroll
    for (int k = 0; k < 6; ++k) {
        __global const float* pk = PL(G, 4 + k, PS);
        f[k] = LD(pk, i); fx[k] = LD(pk, i + 1); fy[k] = LD(pk, jy);
    }
    const float16 dxx = LD(g0, i + 1) - px, dxy = LD(PL(G, 1, PS), i + 1) - py,
                  dxz = LD(PL(G, 2, PS), i + 1) - pz;
    const float16 dyx = LD(g0, jy) - px, dyy = LD(PL(G, 1, PS), jy) - py,
                  dyz = LD(PL(G, 2, PS), jy) - pz;
    const float16 d2x = D3(dxx, dxy, dxz, dxx, dxy, dxz), d2y = D3(dyx, dyy, dyz, dyx, dyy, dyz);
    float16 om, sg, s, sn, cs;
    #pragma unroll
    for (int fld = 0; fld < 2; ++fld) {
        const int b = 3 * fld;
        OMEGA(om, sg, s, f[b], f[b + 1], f[b + 2], fx[b], fx[b + 1], fx[b + 2], dxx, dxy, dxz);
        SINCOS(om, sn, cs);
        ST(PL(EA, 4 * fld + 0, PS), i, valid ? cs : 0.0f);
        ST(PL(EA, 4 * fld + 1, PS), i, valid ? sn : 0.0f);
        const float16 ax = sg * ABS16(s) / (d2x + EPS);
        ST(PL(EA, 8 + 2 * fld, PS), i, valid && hx ? ax : 0.0f);
        OMEGA(om, sg, s, f[b], f[b + 1], f[b + 2], fy[b], fy[b + 1], fy[b + 2], dyx, dyy, dyz);
        SINCOS(om, sn, cs);
        ST(PL(EA, 4 * fld + 2, PS), i, valid ? cs : 0.0f);
        ST(PL(EA, 4 * fld + 3, PS), i, valid ? sn : 0.0f);
        const float16 ay = sg * ABS16(s) / (d2y + EPS);
        ST(PL(EA, 9 + 2 * fld, PS), i, valid && hy ? ay : F16(0.0f));
    }
}

/* One field's contribution from the left/down neighbour (sender is i of the edge):
 * t = psi_k e^{i omega}, conjugated when the signed weight a < 0. */
#define FROM_LOW(ar, ai, qr, qi, c, s, a, mk) {                                             \
    const float16 _tr = (qr) * (c) - (qi) * (s);                                            \
    const float16 _ti = (qr) * (s) + (qi) * (c);                                            \
    const float16 _h = (mk) * ABS16(a);                                                     \
    (ar) += _h * _tr;                                                                       \
    (ai) += (a) < 0.0f ? -_h * _ti : _h * _ti; }
/* From the right/up neighbour (sender is j of the edge): t = psi_k' e^{-i omega}. */
#define FROM_HIGH(ar, ai, qr, qi, c, s, a, mk) {                                            \
    const float16 _qi = (a) < 0.0f ? -(qi) : (qi);                                          \
    const float16 _h = (mk) * ABS16(a);                                                     \
    (ar) += _h * ((qr) * (c) + _qi * (s));                                                  \
    (ai) += _h * (_qi * (c) - (qr) * (s)); }

/* The phases of neighbour J along axis AX (0: x, 1: y) through the edge stored at E
 * (EA planes: cos, sin of omega_U at 2 AX, 2 AX + 1, of omega_V at 4 + 2 AX, 5 + 2 AX,
 * the weights A_U, A_V at 8 + AX, 10 + AX, scaled by OK), added to (ur, ui), (vr, vi). */
#define NEIGHBOUR(FROM, J, E, AX, OK) do {                                              \
    const float16 mk = MPRIME(LD(gm, (J)));                                            \
    const float16 aU = LD(PL(EA, 8 + (AX), PS), (E)) * (OK);                           \
    const float16 aV = LD(PL(EA, 10 + (AX), PS), (E)) * (OK);                          \
    FROM(ur, ui, LD(s0p, (J)), LD(s1p, (J)), LD(PL(EA, 2 * (AX), PS), (E)),            \
         LD(PL(EA, 2 * (AX) + 1, PS), (E)), aU, mk);                                  \
    FROM(vr, vi, LD(s2p, (J)), LD(s3p, (J)), LD(PL(EA, 4 + 2 * (AX), PS), (E)),        \
         LD(PL(EA, 5 + 2 * (AX), PS), (E)), aV, mk); } while (0)

/* One optimisation step over the 4-neighbourhood. parity < 0: Jacobi over the whole grid,
 * Sin -> Sout. parity 0/1: the red-black half sweep of the pixels with (x + y) & 1 == parity,
 * in place (Sin == Sout): every work-item stores its 16 lanes, the other colour unchanged. */
__kernel void optimize(__global const float* G, __global const float* EA,
                       __global const float* Sin, __global float* Sout, const int W,
                       const int H, const int PW, const int PS, const int parity,
                       const float NU, const float EPS, const float MBG,
                       __global const int* ACT, const int CULL)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    if (!SPAN_ACTIVE(x0, y)) {   /* culled: the phases unchanged (0 at level 0) */
        #pragma unroll
        for (int k = 0; k < 4; ++k) ST(PL(Sout, k, PS), i, LD(PL(Sin, k, PS), i));
        return;
    }
    const int16 xv = x0 + LANES;
    __global const float* gm = PL(G, 3, PS);
    __global const float* s0p = PL(Sin, 0, PS);
    __global const float* s1p = PL(Sin, 1, PS);
    __global const float* s2p = PL(Sin, 2, PS);
    __global const float* s3p = PL(Sin, 3, PS);
    float16 ur = 0.0f, ui = 0.0f, vr = 0.0f, vi = 0.0f;
    /* right / up neighbour: the sender j of my +x / +y edge (A = 0 at the border) */
    NEIGHBOUR(FROM_HIGH, i + 1, i, 0, F16(1.0f));
    if (y + 1 < H) NEIGHBOUR(FROM_HIGH, i + PW, i, 1, F16(1.0f));
    /* left / down neighbour: I am the sender of its +x / +y edge (A = 0 when it is outside) */
    NEIGHBOUR(FROM_LOW, i - 1, i - 1, 0, (xv > 0 ? F16(1.0f) : F16(0.0f)));
    if (y > 0) NEIGHBOUR(FROM_LOW, i - PW, i - PW, 1, F16(1.0f));
    const float16 o0 = LD(s0p, i), o1 = LD(s1p, i), o2 = LD(s2p, i), o3 = LD(s3p, i);
    float16 n0, n1, n2, n3;
    NORMALIZE_INTO(n0, n1, ur, ui, o0, o1);
    NORMALIZE_INTO(n2, n3, vr, vi, o2, o3);
    const int16 sel = (xv < W) && (parity < 0 || ((xv + y + parity) & 1) == 0);
    ST(PL(Sout, 0, PS), i, sel ? n0 : o0);
    ST(PL(Sout, 1, PS), i, sel ? n1 : o1);
    ST(PL(Sout, 2, PS), i, sel ? n2 : o2);
    ST(PL(Sout, 3, PS), i, sel ? n3 : o3);
}

/* Red-black Gauss-Seidel, one colour of 32 columns at a time: the 16 pixels of colour
 * ``parity`` (x + y + parity even) of the window x0 .. x0 + 31 of row y are the lanes (columns
 * x0 + 2 l + p, p = (y + parity) & 1), so no lane is computed for nothing. V(q, o): the plane
 * q at the columns x0 + 2 l + o of the row of i (o may add +- PW). The other colour's values are
 * interleaved back on the store (two aligned row stores). Needs PW % 32 == 0. */
#define V(q, o) EVEN(LD(q, i + (o)), LD(q, i + (o) + 16))
#define RB_WINDOW(x0, y, parity) {                                                          \
    const int _aA = !CULL || (ACT[((x0) >> 4) + NA_OF(PW) * (y)] & 1);                      \
    const int _aB = !CULL || (ACT[((x0) >> 4) + 1 + NA_OF(PW) * (y)] & 1);                  \
    const int p = ((y) + (parity)) & 1;                                                     \
    const int i = (x0) + PW * (y);                                                          \
    const int16 xv = (x0) + p + 2 * LANES;                                                  \
    float16 ur = 0.0f, ui = 0.0f, vr = 0.0f, vi = 0.0f;                                     \
    {   const float16 mk = MPRIME(V(gm, p + 1));                                            \
        const float16 aU = V(ea8, p), aV = V(ea10, p);                                      \
        FROM_HIGH(ur, ui, V(s0p, p + 1), V(s1p, p + 1), V(ea0, p), V(ea1, p), aU, mk);      \
        FROM_HIGH(vr, vi, V(s2p, p + 1), V(s3p, p + 1), V(ea4, p), V(ea5, p), aV, mk); }    \
    if ((y) + 1 < H) {                                                                      \
        const int o = p + PW;                                                               \
        const float16 mk = MPRIME(V(gm, o));                                                \
        const float16 aU = V(ea9, p), aV = V(ea11, p);                                      \
        FROM_HIGH(ur, ui, V(s0p, o), V(s1p, o), V(ea2, p), V(ea3, p), aU, mk);              \
        FROM_HIGH(vr, vi, V(s2p, o), V(s3p, o), V(ea6, p), V(ea7, p), aV, mk); }            \
    {   const int o = p - 1;                                                                \
        const float16 mk = MPRIME(V(gm, o));                                                \
        const float16 ok = xv > 0 ? F16(1.0f) : F16(0.0f);                                  \
        const float16 aU = V(ea8, o) * ok, aV = V(ea10, o) * ok;                            \
        FROM_LOW(ur, ui, V(s0p, o), V(s1p, o), V(ea0, o), V(ea1, o), aU, mk);               \
        FROM_LOW(vr, vi, V(s2p, o), V(s3p, o), V(ea4, o), V(ea5, o), aV, mk); }             \
    if ((y) > 0) {                                                                          \
        const int o = p - PW;                                                               \
        const float16 mk = MPRIME(V(gm, o));                                                \
        const float16 aU = V(ea9, o), aV = V(ea11, o);                                      \
        FROM_LOW(ur, ui, V(s0p, o), V(s1p, o), V(ea2, o), V(ea3, o), aU, mk);               \
        FROM_LOW(vr, vi, V(s2p, o), V(s3p, o), V(ea6, o), V(ea7, o), aV, mk); }             \
    const float16 o0 = V(s0p, p), o1 = V(s1p, p), o2 = V(s2p, p), o3 = V(s3p, p);           \
    float16 n0, n1, n2, n3;                                                                 \
    NORMALIZE_INTO(n0, n1, ur, ui, o0, o1);                                                 \
    NORMALIZE_INTO(n2, n3, vr, vi, o2, o3);                                                 \
    const int16 sel = (xv < W) & (LANES < 8 ? (int16)(-_aA) : (int16)(-_aB));               \
    RB_STORE(s0p, sel ? n0 : o0); RB_STORE(s1p, sel ? n1 : o1);                             \
    RB_STORE(s2p, sel ? n2 : o2); RB_STORE(s3p, sel ? n3 : o3); }
#define RB_STORE(q, v) {                                                                    \
    const float16 _o = V(q, 1 - p), _n = (v);                                               \
    const float16 _a = p ? _o : _n, _b = p ? _n : _o;                                       \
    ST(q, i, __builtin_shufflevector(_a, _b, 0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, \
                                     7, 23));                                               \
    ST(q, i + 16, __builtin_shufflevector(_a, _b, 8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, \
                                          14, 30, 15, 31)); }
/* a window of 32 columns is computed when one of its two spans is active; the lanes of an
 * inactive one keep their value (RB_WINDOW's sel) */
#define RB_ACTIVE(x0, y) (!CULL || ((ACT[((x0) >> 4) + NA_OF(PW) * (y)]                       \
                                     | ACT[((x0) >> 4) + 1 + NA_OF(PW) * (y)]) & 1))
#define RB_POINTERS                                                                         \
    __global const float* gm = PL(G, 3, PS);                                                \
    __global const float* ea0 = PL(EA, 0, PS); __global const float* ea1 = PL(EA, 1, PS);   \
    __global const float* ea2 = PL(EA, 2, PS); __global const float* ea3 = PL(EA, 3, PS);   \
    __global const float* ea4 = PL(EA, 4, PS); __global const float* ea5 = PL(EA, 5, PS);   \
    __global const float* ea6 = PL(EA, 6, PS); __global const float* ea7 = PL(EA, 7, PS);   \
    __global const float* ea8 = PL(EA, 8, PS); __global const float* ea9 = PL(EA, 9, PS);   \
    __global const float* ea10 = PL(EA, 10, PS); __global const float* ea11 = PL(EA, 11, PS); \
    __global float* s0p = PL(S, 0, PS); __global float* s1p = PL(S, 1, PS);                 \
    __global float* s2p = PL(S, 2, PS); __global float* s3p = PL(S, 3, PS);

/* One red-black iteration of a band of B rows (y0 = B * id .. y1), full width, in place, with
 * the colours pipelined one row apart so every row's data is read once: red of row r, then
 * black of row r - 1 (its red neighbours r - 2 .. r are final, its own row is read after the
 * red ones of row r used it). Black of the first and last row of a band waits for the
 * neighbouring bands' red: optimize_rb_edge after this launch. Reads of other bands touch
 * only their first / last rows, whose black is not written here: the result equals two full
 * half sweeps. Run with local size 1 (one band a work-group). */
__kernel void optimize_rb(__global const float* G, __global const float* EA,
                          __global float* S, const int W, const int H, const int PW,
                          const int PS, const int B, const float MBG,
                          __global const int* ACT, const int CULL)
{
    const int y0 = B * get_global_id(0);
    const int y1 = y0 + B < H ? y0 + B : H;
    RB_POINTERS
    for (int r = y0; r < y1; ++r) {
        for (int x0 = 0; x0 < PW; x0 += 32)
            if (RB_ACTIVE(x0, r)) RB_WINDOW(x0, r, 0);
        const int q = r - 1;
        if (q > y0 && q < y1 - 1)
            for (int x0 = 0; x0 < PW; x0 += 32)
                if (RB_ACTIVE(x0, q)) RB_WINDOW(x0, q, 1);
    }
}

/* Black of the first and last row of every band (global size PW / 32, 2 * bands). */
__kernel void optimize_rb_edge(__global const float* G, __global const float* EA,
                               __global float* S, const int W, const int H, const int PW,
                               const int PS, const int B, const float MBG,
                               __global const int* ACT, const int CULL)
{
    const int x0 = 32 * get_global_id(0), k = get_global_id(1);
    if (x0 >= PW || k >= 2 * ((H + B - 1) / B)) return;
    int y = B * (k >> 1) + ((k & 1) ? B - 1 : 0);
    y = y < H ? y : H - 1;
    if (!RB_ACTIVE(x0, y)) return;
    RB_POINTERS
    RB_WINDOW(x0, y, 1);
}

/* Push from the 4 nearest coarse pixels A+ (parent P, P + (sx, 0), P + (0, sy), P + (sx, sy);
 * out-of-image ones dropped), with the target and weight of Eq. 10 (m_j = coarse fraction).
 * use_prior: pixels whose prior weight Rw > 0 take the prior phase instead (reprojected and
 * pulled phases at level l_p; pitfall P9: the others are pushed from this frame's coarser
 * levels). If all weights vanish the parent's phase (sign-aligned) is taken. */
#define CLOAD(k, base, par, nbx) {                                                          \
    __global const float* _p = (k) < 10 ? PL(Gc, k, PSc) : PL(Sc, (k) - 10, PSc);          \
    const float16 _c = LD(_p, base), _cm = LD(_p, (base) - 1);                               \
    (par) = DUP(_c); (nbx) = NBX(_cm, _c); }

#define PUSH_ONE(C, okf) {                                                                  \
    const float16 _dx = px - C[0], _dy = py - C[1], _dz = pz - C[2];                        \
    const float16 _d2 = D3(_dx, _dy, _dz, _dx, _dy, _dz);                                   \
    const float16 _mj = (okf) * MPRIME(C[3]);                                               \
    ACC(ur, ui, zx, zy, zz, C[4], C[5], C[6], _dx, _dy, _dz, _d2, C[10], C[11], _mj);       \
    ACC(vr, vi, yx, yy, yz, C[7], C[8], C[9], _dx, _dy, _dz, _d2, C[12], C[13], _mj); }

__kernel void push(__global const float* Gc, __global const float* Sc, const int Wc,
                   const int Hc, const int PWc, const int PSc,
                   __global const float* G, __global float* S, const int W, const int H,
                   const int PW, const int PS, __global const float* R, const int use_prior,
                   const float NU, const float EPS, const float MBG,
                   __global const int* ACT, const int CULL)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    if (!SPAN_ACTIVE(x0, y)) {   /* culled; level 0 (CULL = 2): psi = 0, "no phase" */
        if (CULL > 1 && SPAN_WAS(x0, y)) {   /* (else the buffer holds 0 already) */
            #pragma unroll
            for (int k = 0; k < 4; ++k) ST(PL(S, k, PS), i, F16(0.0f));
        }
        return;
    }
    const int16 xv = x0 + LANES;
    const int16 valid = xv < W;
    const int Py = y >> 1, ny = (y & 1) ? Py + 1 : Py - 1;
    const int iny = ny >= 0 && ny < Hc;
    const int16 nxv = ((xv & 1) != 0) ? (xv >> 1) + 1 : (xv >> 1) - 1;
    const float16 okx = nxv >= 0 && nxv < Wc ? F16(1.0f) : F16(0.0f);
    const float16 oky = F16(iny ? 1.0f : 0.0f);
    const int b0 = (x0 >> 1) + PWc * Py, b1 = (x0 >> 1) + PWc * (iny ? ny : Py);
    const float16 px = LD(PL(G, 0, PS), i), py = LD(PL(G, 1, PS), i), pz = LD(PL(G, 2, PS), i);
    const float16 zx = LD(PL(G, 4, PS), i), zy = LD(PL(G, 5, PS), i), zz = LD(PL(G, 6, PS), i);
    const float16 yx = LD(PL(G, 7, PS), i), yy = LD(PL(G, 8, PS), i), yz = LD(PL(G, 9, PS), i);
    float16 ur = 0.0f, ui = 0.0f, vr = 0.0f, vi = 0.0f;
    float16 C0[14], C1[14];
    #pragma unroll
    for (int k = 0; k < 14; ++k) CLOAD(k, b0, C0[k], C1[k]);
    PUSH_ONE(C0, 1.0f);
    PUSH_ONE(C1, okx);
    /* keep: the parent's phase, conjugated where the direction flips */
    const float16 ki = D3(zx, zy, zz, C0[4], C0[5], C0[6]) < 0.0f ? -C0[11] : C0[11];
    const float16 kv = D3(yx, yy, yz, C0[7], C0[8], C0[9]) < 0.0f ? -C0[13] : C0[13];
    const float16 k0 = C0[10], k2 = C0[12];
    #pragma unroll
    for (int k = 0; k < 14; ++k) CLOAD(k, b1, C0[k], C1[k]);
    PUSH_ONE(C0, oky);
    PUSH_ONE(C1, okx * oky);
    float16 o0, o1, o2, o3;
    NORMALIZE_INTO(o0, o1, ur, ui, k0, ki);
    NORMALIZE_INTO(o2, o3, vr, vi, k2, kv);
    if (use_prior) {
        const int16 pr = LD(PL(R, 4, PS), i) > 0.0f;
        o0 = pr ? LD(PL(R, 0, PS), i) : o0;
        o1 = pr ? LD(PL(R, 1, PS), i) : o1;
        o2 = pr ? LD(PL(R, 2, PS), i) : o2;
        o3 = pr ? LD(PL(R, 3, PS), i) : o3;
    }
    ST(PL(S, 0, PS), i, valid ? o0 : 0.0f);
    ST(PL(S, 1, PS), i, valid ? o1 : 0.0f);
    ST(PL(S, 2, PS), i, valid ? o2 : 0.0f);
    ST(PL(S, 3, PS), i, valid ? o3 : 0.0f);
}

/* Frame coherence, level 0: reproject p_i through the previous view-projection VP (row-major
 * 4x4), read the previous pixel j (nearest), accept it if it is inside, of the same kind
 * (foreground / background) and |p_i - p_j|^2 < TOL2 (the depth test of pitfall P9, in world
 * units), and transport its phase to p_i with the same target rule (sign of <f_i, f_j> against
 * the previous frame's directions). R = transported phases, Rw = 1 accepted, 0 rejected
 * (also where the previous phase is psi = 0: a pixel the previous frame culled). */
__kernel void reproject(__global const float* G, __global const float* Gp,
                        __global const float* Sp, const int W, const int H, const int PW,
                        const int PS, const float16 VP, const float TOL2, __global float* R,
                        const float NU, const float EPS, const float MBG,
                        __global const int* ACT, const int CULL)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    if (!SPAN_ACTIVE(x0, y)) { ST(PL(R, 4, PS), i, F16(0.0f)); return; }
    const int16 xv = x0 + LANES;
    const int16 valid = xv < W;
    const float16 px = LD(PL(G, 0, PS), i), py = LD(PL(G, 1, PS), i), pz = LD(PL(G, 2, PS), i);
    const float16 cw = VP.sc * px + VP.sd * py + VP.se * pz + VP.sf;
    const float16 cx = VP.s0 * px + VP.s1 * py + VP.s2 * pz + VP.s3;
    const float16 cy = VP.s4 * px + VP.s5 * py + VP.s6 * pz + VP.s7;
    const float16 cws = cw != 0.0f ? cw : F16(1.0f);
    const float16 fx = ((cx / cws) + 1.0f) * 0.5f * (float)W - 0.5f;
    const float16 fy = ((cy / cws) + 1.0f) * 0.5f * (float)H - 0.5f;
    const int16 ok0 = cw > 0.0f && fx > -0.5f && fy > -0.5f && fx < (float)W - 0.5f
                      && fy < (float)H - 0.5f;
    int16 jx = ok0 ? __builtin_convertvector(fx + 0.5f, int16) : (int16)(0);
    int16 jy = ok0 ? __builtin_convertvector(fy + 0.5f, int16) : (int16)(0);
    jx = jx < 0 ? (int16)(0) : (jx >= W ? (int16)(W - 1) : jx);
    jy = jy < 0 ? (int16)(0) : (jy >= H ? (int16)(H - 1) : jy);
    const int16 j = jx + PW * jy;
    float16 q[14];
    /* fast paths: a small camera motion maps the 16 lanes to one or two contiguous runs of
     * the previous frame (displacement d = j - i - lane of at most two values): vector loads
     * and a blend instead of 16 scalar loads per plane */
    const int16 d = j - (i + LANES);
    const int8 d8a = d.lo < d.hi ? d.lo : d.hi, d8b = d.lo < d.hi ? d.hi : d.lo;
    const int4 d4a = d8a.lo < d8a.hi ? d8a.lo : d8a.hi, d4b = d8b.lo > d8b.hi ? d8b.lo : d8b.hi;
    const int2 d2a = d4a.lo < d4a.hi ? d4a.lo : d4a.hi, d2b = d4b.lo > d4b.hi ? d4b.lo : d4b.hi;
    const int dmin = d2a.s0 < d2a.s1 ? d2a.s0 : d2a.s1, dmax = d2b.s0 > d2b.s1 ? d2b.s0 : d2b.s1;
    const int16 two = d == dmin || d == dmax;
    const int8 t8 = two.lo & two.hi;
    const int4 t4 = t8.lo & t8.hi;
    const int2 t2 = t4.lo & t4.hi;
    if (dmin == dmax) {
        #pragma unroll
        for (int k = 0; k < 10; ++k) q[k] = LD(PL(Gp, k, PS), i + dmin);
        #pragma unroll
        for (int k = 0; k < 4; ++k) q[10 + k] = LD(PL(Sp, k, PS), i + dmin);
    } else if ((t2.s0 & t2.s1) != 0) {
        const int16 lo = d == dmin;
        #pragma unroll
        for (int k = 0; k < 10; ++k)
            q[k] = lo ? LD(PL(Gp, k, PS), i + dmin) : LD(PL(Gp, k, PS), i + dmax);
        #pragma unroll
        for (int k = 0; k < 4; ++k)
            q[10 + k] = lo ? LD(PL(Sp, k, PS), i + dmin) : LD(PL(Sp, k, PS), i + dmax);
    } else {
        #pragma unroll
        for (int k = 0; k < 10; ++k) GATHER(q[k], PL(Gp, k, PS), j);
        #pragma unroll
        for (int k = 0; k < 4; ++k) GATHER(q[10 + k], PL(Sp, k, PS), j);
    }
    const float16 dx = px - q[0], dy = py - q[1], dz = pz - q[2];
    const float16 d2 = D3(dx, dy, dz, dx, dy, dz);
    const float16 m = LD(PL(G, 3, PS), i);
    /* psi_j = 0: the previous frame did not solve j (culled), nothing to reproject */
    const int16 ok = valid && ok0 && (d2 < TOL2) && ((q[3] > 0.5f) == (m > 0.5f))
                     && (q[10] * q[10] + q[11] * q[11] > 0.25f);
    const float16 zx = LD(PL(G, 4, PS), i), zy = LD(PL(G, 5, PS), i), zz = LD(PL(G, 6, PS), i);
    const float16 yx = LD(PL(G, 7, PS), i), yy = LD(PL(G, 8, PS), i), yz = LD(PL(G, 9, PS), i);
    float16 ur = 0.0f, ui = 0.0f, vr = 0.0f, vi = 0.0f;
    const float16 zero = 0.0f, one = 1.0f;
    /* unit weight (h is irrelevant for a single target); EPS keeps it finite */
    ACC(ur, ui, zx, zy, zz, q[4], q[5], q[6], dx, dy, dz, zero, q[10], q[11], F16(EPS));
    ACC(vr, vi, yx, yy, yz, q[7], q[8], q[9], dx, dy, dz, zero, q[12], q[13], F16(EPS));
    float16 o0, o1, o2, o3;
    NORMALIZE_INTO(o0, o1, ur, ui, one, zero);
    NORMALIZE_INTO(o2, o3, vr, vi, one, zero);
    ST(PL(R, 0, PS), i, valid ? o0 : 0.0f);
    ST(PL(R, 1, PS), i, valid ? o1 : 0.0f);
    ST(PL(R, 2, PS), i, valid ? o2 : 0.0f);
    ST(PL(R, 3, PS), i, valid ? o3 : 0.0f);
    ST(PL(R, 4, PS), i, ok ? one : zero);
}

/* Pull the reprojected phases one level up (A-, Eq. 5 with the target and weight rule of the
 * optimisation, j the finer pixel, weight Rw_j m'_j |<f_i, f_j>| / (|p_i - p_j|^2 + EPS)). */
#define RCHILD(plane, k, v) {                                                              \
    const float16 _a = LD(plane, r0), _b = LD(plane, r0 + 16);                              \
    const float16 _c = LD(plane, r1), _d = LD(plane, r1 + 16);                              \
    v[0][k] = EVEN(_a, _b); v[1][k] = ODD(_a, _b); v[2][k] = EVEN(_c, _d); v[3][k] = ODD(_c, _d); }

__kernel void pull_phase(__global const float* Gf, __global const float* Rf, const int Wf,
                         const int Hf, const int PWf, const int PSf,
                         __global const float* Gc, __global float* Rc, const int Wc,
                         const int PWc, const int PSc,
                         const float NU, const float EPS, const float MBG,
                         __global const int* ACT, const int CULL)
{
    const int X0 = 16 * get_global_id(0), Yc = get_global_id(1);
    if (X0 >= PWc || 2 * Yc >= Hf) return;
    const int o = X0 + PWc * Yc;
    if (CULL && !(ACT[(X0 >> 4) + NA_OF(PWc) * Yc] & 1)) {
        ST(PL(Rc, 4, PSc), o, F16(0.0f));
        return;
    }
    const int16 Xv = X0 + LANES;
    const int16 valid = Xv < Wc;
    const int y0 = 2 * Yc, hy = y0 + 1 < Hf;
    const int r0 = 2 * X0 + PWf * y0, r1 = hy ? r0 + PWf : r0;
    const float16 e1 = 2 * Xv + 1 < Wf ? F16(1.0f) : F16(0.0f);
    const float16 e2 = F16(hy ? 1.0f : 0.0f);
    const float16 ex[4] = {F16(1.0f), e1, e2, e1 * e2};
    const float16 px = LD(PL(Gc, 0, PSc), o), py = LD(PL(Gc, 1, PSc), o),
                  pz = LD(PL(Gc, 2, PSc), o);
    const float16 zx = LD(PL(Gc, 4, PSc), o), zy = LD(PL(Gc, 5, PSc), o),
                  zz = LD(PL(Gc, 6, PSc), o);
    const float16 yx = LD(PL(Gc, 7, PSc), o), yy = LD(PL(Gc, 8, PSc), o),
                  yz = LD(PL(Gc, 9, PSc), o);
    float16 ur = 0.0f, ui = 0.0f, vr = 0.0f, vi = 0.0f;
    float16 anyv = 0.0f;
    #pragma unroll
    for (int c = 0; c < 4; ++c) {
        const int rr = (c < 2 ? r0 : r1) + (c & 1);
        float16 ch[15];
        #pragma unroll
        for (int k = 0; k < 15; ++k) {
            __global const float* pl = k < 10 ? PL(Gf, k, PSf) : PL(Rf, k - 10, PSf);
            const float16 _a = LD(pl, rr - (c & 1)), _b = LD(pl, rr - (c & 1) + 16);
            ch[k] = (c & 1) ? ODD(_a, _b) : EVEN(_a, _b);
        }
        const float16 rw = ex[c] * ch[14];
        const float16 dx = px - ch[0], dy = py - ch[1], dz = pz - ch[2];
        const float16 d2 = D3(dx, dy, dz, dx, dy, dz);
        const float16 mj = rw * MPRIME(ch[3]);
        ACC(ur, ui, zx, zy, zz, ch[4], ch[5], ch[6], dx, dy, dz, d2, ch[10], ch[11], mj);
        ACC(vr, vi, yx, yy, yz, ch[7], ch[8], ch[9], dx, dy, dz, d2, ch[12], ch[13], mj);
        anyv = rw > 0.0f ? F16(1.0f) : anyv;
    }
    const float16 one = 1.0f, zero = 0.0f;
    float16 o0, o1, o2, o3;
    NORMALIZE_INTO(o0, o1, ur, ui, one, zero);
    NORMALIZE_INTO(o2, o3, vr, vi, one, zero);
    const float16 n2 = ur * ur + ui * ui;
    ST(PL(Rc, 0, PSc), o, valid ? o0 : 0.0f);
    ST(PL(Rc, 1, PSc), o, valid ? o1 : 0.0f);
    ST(PL(Rc, 2, PSc), o, valid ? o2 : 0.0f);
    ST(PL(Rc, 3, PSc), o, valid ? o3 : 0.0f);
    ST(PL(Rc, 4, PSc), o, valid && anyv > 0.0f && n2 > 1e-30f ? one : zero);
}

/* Fill the phases of a level with psi = 1 (the top level: w = 1, u = v = 0). */
__kernel void init_top(__global float* S, const int W, const int H, const int PW, const int PS)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    const int16 valid = x0 + LANES < W;
    ST(PL(S, 0, PS), i, valid ? F16(1.0f) : F16(0.0f));
    ST(PL(S, 1, PS), i, F16(0.0f));
    ST(PL(S, 2, PS), i, valid ? F16(1.0f) : F16(0.0f));
    ST(PL(S, 3, PS), i, F16(0.0f));
}

/* Level 0 output: background pixels with an accepted reprojection keep the previous phase
 * (copied into S too, for the next frame); U, V = fract(arg / 2 pi + 1/2) in [0, 1), written
 * as (H, W, 2) interleaved with pitch W. */
__kernel void finish(__global const float* G, __global float* S, __global const float* R,
                     const int use_prior, const int W, const int H, const int PW,
                     const int PS, __global float* UV, __global const int* ACT, const int CULL)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= PW || y >= H) return;   /* past the level (nd_range's rounding) */
    const int i = x0 + PW * y;
    const int16 xv = x0 + LANES;
    float16 u = 0.5f, v = 0.5f;   /* culled span: psi = 0 stays, U = V = 1/2 */
    if (!SPAN_ACTIVE(x0, y) && !(ACT[(x0 >> 4) + NA_OF(PW) * y] & 2))
        return;   /* U = V = 1/2 there already: the previous frame did not solve it either */
    if (SPAN_ACTIVE(x0, y)) {
        float16 s0 = LD(PL(S, 0, PS), i), s1 = LD(PL(S, 1, PS), i);
        float16 s2 = LD(PL(S, 2, PS), i), s3 = LD(PL(S, 3, PS), i);
        if (use_prior) {
            const int16 pr = LD(PL(G, 3, PS), i) < 0.5f && LD(PL(R, 4, PS), i) > 0.0f
                             && xv < W;
            s0 = pr ? LD(PL(R, 0, PS), i) : s0;
            s1 = pr ? LD(PL(R, 1, PS), i) : s1;
            s2 = pr ? LD(PL(R, 2, PS), i) : s2;
            s3 = pr ? LD(PL(R, 3, PS), i) : s3;
            ST(PL(S, 0, PS), i, s0); ST(PL(S, 1, PS), i, s1);
            ST(PL(S, 2, PS), i, s2); ST(PL(S, 3, PS), i, s3);
        }
        ATAN2(u, s1, s0);
        ATAN2(v, s3, s2);
        u = u * INV_TWO_PI + 0.5f;
        v = v * INV_TWO_PI + 0.5f;
        u = u - __builtin_convertvector(__builtin_convertvector(u, int16), float16);
        v = v - __builtin_convertvector(__builtin_convertvector(v, int16), float16);
        u = u < 0.0f ? u + 1.0f : u;
        v = v < 0.0f ? v + 1.0f : v;
        u = u >= 1.0f ? F16(0.0f) : u;
        v = v >= 1.0f ? F16(0.0f) : v;
    }
    __global float* out = UV + 2 * (x0 + W * y);
    if (x0 + 16 <= W) {   /* interleave (u, v) by two shuffles, two unaligned row stores */
        *(__global f16u*)out = __builtin_shufflevector(u, v, 0, 16, 1, 17, 2, 18, 3, 19, 4, 20,
                                                       5, 21, 6, 22, 7, 23);
        *(__global f16u*)(out + 16) = __builtin_shufflevector(u, v, 8, 24, 9, 25, 10, 26, 11,
                                                              27, 12, 28, 13, 29, 14, 30, 15, 31);
        return;
    }
    union { float a[16]; float16 v; } uu, vv;
    uu.v = u; vv.v = v;
    const int n = W - x0 < 16 ? W - x0 : 16;
    for (int l = 0; l < n; ++l) { out[2 * l] = uu.a[l]; out[2 * l + 1] = vv.a[l]; }
}
