/* pullpush.cl -- generic pull-push pyramid (Gortler et al. 1996; topology and bi-quadratic
 * B-spline push of Marroquim, Kraus & Cavalcanti 2007; seed paper Lichtenberg et al. 2019,
 * section 3.3, Eqs. 4-9 with Eq. 9 corrected). Equations and border rules: see
 * vesselvtk/render/pyramid.py, whose numpy reference is the oracle of these kernels.
 *
 * Layout: level l is H_l x W_l (ceil halving down to 1x1), values (H, W, C) interleaved,
 * weights (H, W), positions (H, W, NPOS); index x + W y. Every stored weight is clamped to
 * [0, 1]; level 0 (the caller's buffers) is clamped on read, and values under zero weight are
 * never multiplied (they may be NaN).
 *
 * Compile-time settings (prepended by the host):
 *   C          channels
 *   NPOS       position channels of the per-neighbour push factor (0 = off)
 *   FACTOR(d2), EPS   per-neighbour factor of the push weights (NPOS > 0)
 *   POW_K(r, x)       only for a non-integer k: r = x^k (else KBITS below)
 * Run-time arguments (so that one program serves every mode):
 *   mean       0: pull h = 1 (sum, then min(w, 1)); 1: h = 1/|A-| over the children present
 *   ha, hb     1D push weights of the parent and of the neighbour (bspline 3/4, 1/4; box 1/2)
 *   kbits      integer k (1 .. 4095): x^k by unrolled squarings, stopping at k's top bit and
 *              flushing powers below 1e-18 to zero (denormals are very slow on x86 CPUs)
 * PoCL on CPU: only operators and ternaries (min/max/select/fma are out-of-line calls there).
 */

#define CLAMP01(v) ((v) > 1.0f ? 1.0f : ((v) > 0.0f ? (v) : 0.0f))
#define WG(w, g) ((w) > 0.0f ? (w) * (g) : 0.0f)

/* One coarse pixel (X, Y) from its in-image children (2X + a, 2Y + b). */
__kernel void pull(__global const float* gf, __global const float* wf,
                   __global const float* pf, const int Wf, const int Hf,
                   __global float* gc, __global float* wc, __global float* pc, const int Wc,
                   const int mean)
{
    const int X = get_global_id(0), Y = get_global_id(1);
    const int x0 = 2 * X, y0 = 2 * Y;
    if (X >= Wc || y0 >= Hf) return;
    const int hx = x0 + 1 < Wf, hy = y0 + 1 < Hf;
    const int x1 = hx ? x0 + 1 : x0, y1 = hy ? y0 + 1 : y0;
    const int i00 = x0 + Wf * y0, i01 = x1 + Wf * y0, i10 = x0 + Wf * y1, i11 = x1 + Wf * y1;
    float t;
    t = wf[i00]; const float w00 = CLAMP01(t);
    t = wf[i01]; const float w01 = hx ? CLAMP01(t) : 0.0f;
    t = wf[i10]; const float w10 = hy ? CLAMP01(t) : 0.0f;
    t = wf[i11]; const float w11 = (hx & hy) ? CLAMP01(t) : 0.0f;
    const float sw = (w00 + w01) + (w10 + w11);
    const int o = X + Wc * Y;
#pragma unroll
    for (int c = 0; c < C; ++c) {
        const float s = (WG(w00, gf[C * i00 + c]) + WG(w01, gf[C * i01 + c]))
                      + (WG(w10, gf[C * i10 + c]) + WG(w11, gf[C * i11 + c]));
        gc[C * o + c] = sw > 0.0f ? s / sw : 0.0f;
    }
    const float cnt = (float)((1 + hx) * (1 + hy));
    const float wn = mean ? sw / cnt : sw;
    wc[o] = wn > 1.0f ? 1.0f : wn;
#if NPOS > 0
    const float mx = hx ? 1.0f : 0.0f, my = hy ? 1.0f : 0.0f;
#pragma unroll
    for (int c = 0; c < NPOS; ++c) {
        pc[NPOS * o + c] = ((pf[NPOS * i00 + c] + mx * pf[NPOS * i01 + c])
                          + (my * pf[NPOS * i10 + c] + mx * my * pf[NPOS * i11 + c])) / cnt;
    }
#endif
}

/* One fine pixel (x, y): push from its 4 nearest coarse pixels, then blend with its pulled
 * value. go/wo may alias gf/wf (in place). */
__kernel void push(__global const float* gc, __global const float* wc,
                   __global const float* pc, const int Wc, const int Hc,
                   __global const float* gf, __global const float* wf,
                   __global const float* pf,
                   __global float* go, __global float* wo, const int Wf, const int Hf,
                   const float ha, const float hb, const int kbits)
{
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= Wf || y >= Hf) return;
    const int P = x >> 1, Q = y >> 1;
    int nx = (x & 1) ? P + 1 : P - 1;
    int ny = (y & 1) ? Q + 1 : Q - 1;
    const int inx = nx >= 0 && nx < Wc, iny = ny >= 0 && ny < Hc;
    nx = inx ? nx : P;
    ny = iny ? ny : Q;
    const float hax = inx ? ha : 1.0f, hbx = inx ? hb : 0.0f;
    const float hay = iny ? ha : 1.0f, hby = iny ? hb : 0.0f;
    const int j00 = P + Wc * Q, j01 = nx + Wc * Q, j10 = P + Wc * ny, j11 = nx + Wc * ny;
    float h00 = hay * hax, h01 = hay * hbx, h10 = hby * hax, h11 = hby * hbx;
    const int i = x + Wf * y;
#if NPOS > 0
    {
        float d00 = 0.0f, d01 = 0.0f, d10 = 0.0f, d11 = 0.0f;
#pragma unroll
        for (int c = 0; c < NPOS; ++c) {
            const float p = pf[NPOS * i + c];
            float e;
            e = p - pc[NPOS * j00 + c]; d00 = e * e + d00;
            e = p - pc[NPOS * j01 + c]; d01 = e * e + d01;
            e = p - pc[NPOS * j10 + c]; d10 = e * e + d10;
            e = p - pc[NPOS * j11 + c]; d11 = e * e + d11;
        }
        float d2;
        d2 = d00; h00 = h00 * FACTOR(d2);
        d2 = d01; h01 = h01 * FACTOR(d2);
        d2 = d10; h10 = h10 * FACTOR(d2);
        d2 = d11; h11 = h11 * FACTOR(d2);
    }
    const float hs = (h00 + h01) + (h10 + h11);
#endif
    const float a00 = h00 * wc[j00], a01 = h01 * wc[j01];
    const float a10 = h10 * wc[j10], a11 = h11 * wc[j11];
    const float den = (a00 + a01) + (a10 + a11);
#if NPOS > 0
    const float what = hs > 0.0f ? den / hs : 0.0f;
#else
    const float what = den;
#endif
    const float t = wf[i];
    const float wi = CLAMP01(t);
    float pk;
#ifdef POW_K
    POW_K(pk, 1.0f - wi);
#else
    {
        float p = 1.0f - wi;
        pk = 1.0f;
        /* flush tiny powers to 0: denormals are ~100x slower on x86 (alpha changes < 1e-18) */
#define SQ(b) if (kbits & (1 << (b))) { pk = pk * p; pk = pk > 1e-18f ? pk : 0.0f; } \
              if (kbits >> ((b) + 1)) { p = p * p; p = p > 1e-12f ? p : 0.0f; }
        SQ(0) SQ(1) SQ(2) SQ(3) SQ(4) SQ(5) SQ(6) SQ(7) SQ(8) SQ(9) SQ(10) SQ(11)
#undef SQ
    }
#endif
    const float alpha = 1.0f - pk;
#pragma unroll
    for (int c = 0; c < C; ++c) {
        const float s = (a00 * gc[C * j00 + c] + a01 * gc[C * j01 + c])
                      + (a10 * gc[C * j10 + c] + a11 * gc[C * j11 + c]);
        const float ghat = den > 0.0f ? s / den : 0.0f;
        const float gi = gf[C * i + c];
        /* alpha = 1 keeps g exactly; g^ + alpha (g - g^) reproduces constants exactly */
        go[C * i + c] = alpha >= 1.0f ? gi : (alpha > 0.0f ? alpha * (gi - ghat) + ghat : ghat);
    }
    const float wn = alpha * (wi - what) + what;
    wo[i] = CLAMP01(wn);
}

#if C == 1 && NPOS == 0 && !defined(POW_K)
/* Explicit float16 variants for scalar depth-like images (PoCL vectorises float16 well).
 * pull16: one work-item = 16 coarse pixels of one row; needs Wf == 2 Wc and Wc % 16 == 0.
 * push16: one work-item = 16 fine pixels of one row; needs Wf % 16 == 0 (Wc = Wf / 2).
 * Same equations, same border rules as pull / push above (rows may be odd). */
/* The level-0 inputs gf, wf (the caller's image) are IN_T: float, or double in the program
 * built with -DVV_IN_DOUBLE (pull_push of float64 numpy arrays: read where they lie and
 * converted in the lanes, instead of a host conversion pass). */
/* The caller's memory (USE_HOST_PTR) is aligned only to its element: unaligned vector types. */
#ifdef VV_IN_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double IN_T;
typedef double d16u __attribute__((ext_vector_type(16), aligned(8)));
#define LD_IN16(p) __builtin_convertvector(*(__global const d16u*)(p), float16)
#else
typedef float IN_T;
typedef float f16u __attribute__((ext_vector_type(16), aligned(4)));
#define LD_IN16(p) __builtin_convertvector(*(__global const f16u*)(p), float16)
#endif
#define CL16(v) ((v) > 1.0f ? (float16)1.0f : ((v) > 0.0f ? (v) : (float16)0.0f))
#define WG16(w, g) ((w) > 0.0f ? (w) * (g) : (float16)0.0f)
#define EVEN16(a, b) ((float16)((a).even, (b).even))
#define ODD16(a, b) ((float16)((a).odd, (b).odd))

__kernel void pull16(__global const IN_T* gf, __global const IN_T* wf, const int Wf,
                     const int Hf, __global float* gc, __global float* wc, const int Wc,
                     const int mean)
{
    const int X = 16 * get_global_id(0), Y = get_global_id(1);
    const int y0 = 2 * Y, hy = y0 + 1 < Hf;
    if (X >= Wc || y0 >= Hf) return;
    const int y1 = hy ? y0 + 1 : y0;
    __global const IN_T* g0 = gf + Wf * y0 + 2 * X;
    __global const IN_T* g1 = gf + Wf * y1 + 2 * X;
    __global const IN_T* w0 = wf + Wf * y0 + 2 * X;
    __global const IN_T* w1 = wf + Wf * y1 + 2 * X;
    float16 a, b, t;
    a = LD_IN16(w0); a = CL16(a); b = LD_IN16(w0 + 16); b = CL16(b);
    float16 wa = EVEN16(a, b), wb = ODD16(a, b);
    t = LD_IN16(g0); const float16 gA = t; t = LD_IN16(g0 + 16);
    float16 ga = EVEN16(gA, t), gb = ODD16(gA, t);
    float16 s = WG16(wa, ga) + WG16(wb, gb);
    float16 sw = wa + wb;
    a = LD_IN16(w1); a = CL16(a); b = LD_IN16(w1 + 16); b = CL16(b);
    const float my = hy ? 1.0f : 0.0f;
    wa = my * EVEN16(a, b); wb = my * ODD16(a, b);
    t = LD_IN16(g1); const float16 gB = t; t = LD_IN16(g1 + 16);
    ga = EVEN16(gB, t); gb = ODD16(gB, t);
    s = s + (WG16(wa, ga) + WG16(wb, gb));
    sw = sw + (wa + wb);
    const float16 gout = sw > 0.0f ? s / sw : (float16)0.0f;
    const float inv = mean ? (hy ? 0.25f : 0.5f) : 1.0f;
    float16 wn = sw * inv;
    wn = wn > 1.0f ? (float16)1.0f : wn;
    *(__global float16*)(gc + Wc * Y + X) = gout;
    *(__global float16*)(wc + Wc * Y + X) = wn;
}

/* horizontal A+ of one coarse row: parent lanes (c0 c0 c1 c1 ..) and neighbour lanes
 * (left c1 c0 c2 c1 c3 .. c6 right) */
#define PAR16(c) ((float16)((c).s0, (c).s0, (c).s1, (c).s1, (c).s2, (c).s2, (c).s3, (c).s3, \
                            (c).s4, (c).s4, (c).s5, (c).s5, (c).s6, (c).s6, (c).s7, (c).s7))
#define NB16(c, l, r) ((float16)((l), (c).s1, (c).s0, (c).s2, (c).s1, (c).s3, (c).s2, (c).s4, \
                                 (c).s3, (c).s5, (c).s4, (c).s6, (c).s5, (c).s7, (c).s6, (r)))

__kernel void push16(__global const float* gc, __global const float* wc, const int Wc,
                     const int Hc, __global const IN_T* gf, __global const IN_T* wf,
                     __global float* go, __global float* wo, const int Wf, const int Hf,
                     const float ha, const float hb, const int kbits)
{
    const int x = 16 * get_global_id(0), y = get_global_id(1);
    if (x >= Wf || y >= Hf) return;
    const int m = x >> 1, Q = y >> 1;
    int ny = (y & 1) ? Q + 1 : Q - 1;
    const int iny = ny >= 0 && ny < Hc;
    ny = iny ? ny : Q;
    const float hyp = iny ? ha : 1.0f, hyn = iny ? hb : 0.0f;
    const int inl = m > 0, inr = m + 8 < Wc;
    const int il = inl ? m - 1 : m, ir = inr ? m + 8 : m + 7;
    /* lane weights: lane 0's neighbour is left, lane 15's is right */
    float16 hxp = (float16)ha, hxn = (float16)hb;
    hxp.s0 = inl ? ha : 1.0f; hxn.s0 = inl ? hb : 0.0f;
    hxp.sf = inr ? ha : 1.0f; hxn.sf = inr ? hb : 0.0f;
    float8 cw, cg;
    float lw, rw, lg, rg;
    float16 den, s;
    {   /* row Q */
        const int o = Wc * Q;
        cw = *(__global const float8*)(wc + o + m);
        cg = *(__global const float8*)(gc + o + m) * cw;
        lw = wc[o + il]; rw = wc[o + ir];
        lg = gc[o + il] * lw; rg = gc[o + ir] * rw;
        den = hyp * (hxp * PAR16(cw) + hxn * NB16(cw, lw, rw));
        s = hyp * (hxp * PAR16(cg) + hxn * NB16(cg, lg, rg));
    }
    {   /* row ny */
        const int o = Wc * ny;
        cw = *(__global const float8*)(wc + o + m);
        cg = *(__global const float8*)(gc + o + m) * cw;
        lw = wc[o + il]; rw = wc[o + ir];
        lg = gc[o + il] * lw; rg = gc[o + ir] * rw;
        den = hyn * (hxp * PAR16(cw) + hxn * NB16(cw, lw, rw)) + den;
        s = hyn * (hxp * PAR16(cg) + hxn * NB16(cg, lg, rg)) + s;
    }
    const float16 ghat = den > 0.0f ? s / den : (float16)0.0f;
    const int i = x + Wf * y;
    float16 wi = LD_IN16(wf + i);
    wi = CL16(wi);
    const float16 gi = LD_IN16(gf + i);
    float16 p = 1.0f - wi, pk = (float16)1.0f;
#define SQ16(b) if (kbits & (1 << (b))) { pk = pk * p; pk = pk > 1e-18f ? pk : (float16)0.0f; } \
                if (kbits >> ((b) + 1)) { p = p * p; p = p > 1e-12f ? p : (float16)0.0f; }
    SQ16(0) SQ16(1) SQ16(2) SQ16(3) SQ16(4) SQ16(5) SQ16(6) SQ16(7) SQ16(8) SQ16(9) SQ16(10)
    SQ16(11)
#undef SQ16
    const float16 alpha = 1.0f - pk;
    const float16 gn = alpha >= 1.0f ? gi : (alpha > 0.0f ? alpha * (gi - ghat) + ghat : ghat);
    float16 wn = alpha * (wi - den) + den;
    wn = CL16(wn);
    *(__global float16*)(go + i) = gn;
    *(__global float16*)(wo + i) = wn;
}
#endif
