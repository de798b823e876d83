/* frame.cl -- the glue of the device-resident frame (vesselvtk/render/frame.py FramePipeline):
 * background depth inputs for the pull-push (S4, seed section 3.4), unprojection of the
 * reconstructed depth with normals from the cross product of first differences (pitfall P7),
 * and the shading + pattern pass (Blinn-Phong headlight, silhouettes, Son et al. 2011 structure
 * grid primitives from (U, V); numpy references: vesselvtk/render/shading.py shade() and
 * vesselvtk/render/patterns.py pattern_ink()).
 * Images are W x H, pixel (i, j) at i + W j, row 0 at the bottom; positions are the tracer's
 * local coordinates (world - origin). Operators and ternaries only (PoCL: built-ins are calls).
 */
#include "vv_builtins.h"

#define DOT3(a, b) ((a).x * (b).x + (a).y * (b).y + (a).z * (b).z)
#define CLAMP01(v) ((v) < 0.0f ? 0.0f : ((v) > 1.0f ? 1.0f : (v)))
#define SMOOTH(e0, e1, x, out) { float _t = ((x) - (e0)) / ((e1) - (e0) > 1e-12f ? (e1) - (e0) : 1e-12f); \
    _t = CLAMP01(_t); (out) = _t * _t * (3.0f - 2.0f * _t); }
#define LOAD3(b, k) ((float3)((b)[3 * (k)], (b)[3 * (k) + 1], (b)[3 * (k) + 2]))
#define STORE3(b, k, v) { (b)[3 * (k)] = (v).x; (b)[3 * (k) + 1] = (v).y; (b)[3 * (k) + 2] = (v).z; }

/* Pull-push inputs of the background depth: every hit (segment != -1: a vessel, or a
 * Scene's organ, cut face or part, labels <= -2) w = 1, g = depth (kept exactly); misses
 * w = 0. The mask of S5 (the foreground its parameterization follows) is the vessels only
 * (segment >= 0): a Scene's other parts are background to the parameterization, with their
 * true positions and normals (bg_unproject), and never carry the pattern. */
__kernel void bg_prep(__global const float* depth, __global const int* seg,
                      __global float* g, __global float* w, __global float* mask, const int n)
{
    const int i0 = 16 * get_global_id(0);   /* 16 pixels an item (n = W H in all) */
    if (i0 >= n) return;
    if (i0 + 16 <= n) {
        const int16 s = *(__global const int16*)(seg + i0);
        const int16 hit = s != (int16)(-1);
        *(__global float16*)(g + i0) = hit ? *(__global const float16*)(depth + i0)
                                           : (float16)(0.0f);
        *(__global float16*)(w + i0) = hit ? (float16)(1.0f) : (float16)(0.0f);
        *(__global float16*)(mask + i0) = s >= (int16)(0) ? (float16)(1.0f) : (float16)(0.0f);
        return;
    }
    for (int i = i0; i < n; ++i) {
        const int hit = seg[i] != -1;
        g[i] = hit ? depth[i] : 0.0f;
        w[i] = hit ? 1.0f : 0.0f;
        mask[i] = seg[i] >= 0 ? 1.0f : 0.0f;
    }
}

/* (x, y) pixel and z-buffer depth -> local position through IVP (row-major inverse VP). */
#define UNPROJ(out, IVP, x, y, d) {                                                        \
    const float _nx = 2.0f * ((float)(x) + 0.5f) / (float)W - 1.0f;                       \
    const float _ny = 2.0f * ((float)(y) + 0.5f) / (float)H - 1.0f;                       \
    const float _nz = 2.0f * (d) - 1.0f;                                                  \
    const float _w = IVP.sc * _nx + IVP.sd * _ny + IVP.se * _nz + IVP.sf;                 \
    (out) = (float3)(IVP.s0 * _nx + IVP.s1 * _ny + IVP.s2 * _nz + IVP.s3,                 \
                     IVP.s4 * _nx + IVP.s5 * _ny + IVP.s6 * _nz + IVP.s7,                 \
                     IVP.s8 * _nx + IVP.s9 * _ny + IVP.sa * _nz + IVP.sb) / _w; }

/* Full positions and normals: hits (segment != -1) from the tracer, misses unprojected from the
 * reconstructed depth, normal = normalize(dp/dx x dp/dy) (central differences of the
 * unprojected positions, one-sided at the border), turned toward the eye.
 * One work-item = 16 pixels of a row as float16 lanes (global size (ceil(W / 16), H)); the
 * spans at the row's ends (their neighbours leave the row) take the per-pixel form. */
#define BG_PIXEL(x, y) {                                                                   \
    const int i = (x) + W * (y);                                                          \
    if (seg[i] != -1) {                                                                   \
        STORE3(pos, i, LOAD3(tpos, i));                                                   \
        STORE3(nrm, i, LOAD3(tnrm, i));                                                   \
    } else {                                                                              \
        const int xl = (x) > 0 ? (x) - 1 : (x), xr = (x) + 1 < W ? (x) + 1 : (x);          \
        const int yd = (y) > 0 ? (y) - 1 : (y), yu = (y) + 1 < H ? (y) + 1 : (y);          \
        float3 p, pl, pr, pd, pu;                                                         \
        UNPROJ(p, IVP, (x), (y), full[i]);                                                \
        UNPROJ(pl, IVP, xl, (y), full[xl + W * (y)]);                                     \
        UNPROJ(pr, IVP, xr, (y), full[xr + W * (y)]);                                     \
        UNPROJ(pd, IVP, (x), yd, full[(x) + W * yd]);                                     \
        UNPROJ(pu, IVP, (x), yu, full[(x) + W * yu]);                                     \
        const float3 dx = pr - pl, dy = pu - pd;                                          \
        float3 n = (float3)(dx.y * dy.z - dx.z * dy.y, dx.z * dy.x - dx.x * dy.z,         \
                            dx.x * dy.y - dx.y * dy.x);                                   \
        const float l2 = DOT3(n, n);                                                      \
        n = l2 > 1e-30f ? n / VV_SQRT1(l2) : (float3)(0.0f, 0.0f, 1.0f);                  \
        const float3 v = EYE.xyz - p;                                                     \
        n = DOT3(n, v) < 0.0f ? -n : n;                                                   \
        STORE3(pos, i, p);                                                                \
        STORE3(nrm, i, n);                                                                \
    } }

typedef float f16u __attribute__((ext_vector_type(16), aligned(4)));
#define LDU16(p) (*(__global const f16u*)(p))
/* UNPROJ for 16 lanes: pixel columns X (float16), row YF, depths D */
#define UNPROJ16(OX, OY, OZ, X, YF, D) {                                                   \
    const float16 _nx = 2.0f * ((X) + 0.5f) / (float)W - 1.0f;                            \
    const float _ny = 2.0f * ((float)(YF) + 0.5f) / (float)H - 1.0f;                      \
    const float16 _nz = 2.0f * (D) - 1.0f;                                                \
    const float16 _w = IVP.sc * _nx + IVP.sd * _ny + IVP.se * _nz + IVP.sf;               \
    OX = (IVP.s0 * _nx + IVP.s1 * _ny + IVP.s2 * _nz + IVP.s3) / _w;                      \
    OY = (IVP.s4 * _nx + IVP.s5 * _ny + IVP.s6 * _nz + IVP.s7) / _w;                      \
    OZ = (IVP.s8 * _nx + IVP.s9 * _ny + IVP.sa * _nz + IVP.sb) / _w; }

__kernel void bg_unproject(__global const float* full, __global const int* seg,
                           __global const float* tpos, __global const float* tnrm,
                           const int W, const int H, const float16 IVP, const float4 EYE,
                           __global float* pos, __global float* nrm)
{
    const int x0 = 16 * get_global_id(0), y = get_global_id(1);
    if (x0 >= W || y >= H) return;
    if (x0 == 0 || x0 + 17 > W) {   /* the row's ends: per pixel */
        const int x1 = x0 + 16 < W ? x0 + 16 : W;
        for (int x = x0; x < x1; ++x) BG_PIXEL(x, y)
        return;
    }
    const int yd = y > 0 ? y - 1 : y, yu = y + 1 < H ? y + 1 : y;
    const float16 X = (float16)((float)x0) + (float16)(0.f, 1.f, 2.f, 3.f, 4.f, 5.f, 6.f, 7.f,
                                                        8.f, 9.f, 10.f, 11.f, 12.f, 13.f,
                                                        14.f, 15.f);
    __global const float* row = full + x0 + W * y;
    float16 px, py, pz, lx, ly, lz, rx, ry, rz, dxx, dxy, dxz, ux, uy, uz;
    UNPROJ16(px, py, pz, X, y, LDU16(row));
    UNPROJ16(lx, ly, lz, X - 1.0f, y, LDU16(row - 1));
    UNPROJ16(rx, ry, rz, X + 1.0f, y, LDU16(row + 1));
    UNPROJ16(dxx, dxy, dxz, X, yd, LDU16(full + x0 + W * yd));
    UNPROJ16(ux, uy, uz, X, yu, LDU16(full + x0 + W * yu));
    const float16 ax = rx - lx, ay = ry - ly, az = rz - lz;      /* dp/dx */
    const float16 bx = ux - dxx, by = uy - dxy, bz = uz - dxz;   /* dp/dy */
    float16 nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
    const float16 l2 = nx * nx + ny * ny + nz * nz;
    const int16 ok = l2 > 1e-30f;
    const float16 len = VV_SQRT16(l2);
    nx = ok ? nx / len : (float16)(0.0f);
    ny = ok ? ny / len : (float16)(0.0f);
    nz = ok ? nz / len : (float16)(1.0f);
    const float16 fl = nx * (EYE.x - px) + ny * (EYE.y - py) + nz * (EYE.z - pz);
    nx = fl < 0.0f ? -nx : nx; ny = fl < 0.0f ? -ny : ny; nz = fl < 0.0f ? -nz : nz;
    union { float16 v; float a[16]; } Px, Py, Pz, Nx, Ny, Nz;
    Px.v = px; Py.v = py; Pz.v = pz; Nx.v = nx; Ny.v = ny; Nz.v = nz;
    const int i0 = x0 + W * y;
    for (int l = 0; l < 16; ++l) {
        const int i = i0 + l;
        if (seg[i] != -1) {
            STORE3(pos, i, LOAD3(tpos, i));
            STORE3(nrm, i, LOAD3(tnrm, i));
        } else {
            pos[3 * i] = Px.a[l]; pos[3 * i + 1] = Py.a[l]; pos[3 * i + 2] = Pz.a[l];
            nrm[3 * i] = Nx.a[l]; nrm[3 * i + 1] = Ny.a[l]; nrm[3 * i + 2] = Nz.a[l];
        }
    }
}

/* |grad F| (periods per pixel) from wrapped differences, the smaller one-sided one inside;
 * a neighbour whose guide (GD, 2 floats a pixel) points against the pixel's counts as -F
 * (its phase was conjugated, P5). k: index into F, g: the pixel's index. */
#define WRAP(d) ((d) - VV_FLOOR1((d) + 0.5f))
#define ALIGNED(F, k, g) ((GD[2 * (g)] * g0x + GD[2 * (g) + 1] * g0y) < 0.0f ? -F[k] : F[k])
#define GRAD1(F, k0, km, kp, gm, gp, has_m, has_p, out) {                                  \
    const float _dp = WRAP(ALIGNED(F, kp, gp) - F[k0]);                                    \
    const float _dm = WRAP(F[k0] - ALIGNED(F, km, gm));                                    \
    const float _ap = _dp < 0.0f ? -_dp : _dp, _am = _dm < 0.0f ? -_dm : _dm;              \
    (out) = (has_m && has_p) ? (_ap < _am ? _dp : _dm) : (has_p ? _dp : (has_m ? _dm : 0.0f)); }

/* Shading + pattern, one pixel: Blinn-Phong headlight (shading.shade); on vessel rays depth
 * shadows (contour_dmin < min(m |t - contour_t|, a footprints), CS = (contour width px,
 * m, a px (0: off), strength)) and inner contours (contour_dmin < CS.x footprints, black);
 * silhouette on missed rays with dmin < d_s (pixel footprint at dmin_t), then the pattern
 * ink (patterns.pattern_ink,
 * STYLE 0 grid, 1 stipple, 2 hatch, -1 none) where the pixel is foreground and its edge is
 * selected (WHERE[segment] != 0), composited in black. Output RGBA, row 0 at the bottom.
 * CAM: the tracer's 32 camera coefficients (rays, footprint). COL: RGB per edge (NCOL edges).
 * A Scene's other parts (segment -2 organ, -3 cut face, -4 - i part i: k = -2 - segment)
 * take LCOL[k] (NLCOL colours, grey beyond), two-sided Blinn-Phong (|n . d|), and an
 * outline (colour times OUTLINE) where a 4-neighbour is a vessel or a part of a larger label
 * (the rim of the cut drawn on the cut face, a tumour's outline on the tumour, a vessel's
 * on the organ side, so vessel pixels keep their colour and pattern) and where the ray
 * passed within SIL footprints of another surface before the hit (contour_dmin: the
 * silhouette of a vessel or a fold of the organ in front). */
__kernel void shade(__global const int* seg, __global const float* nrm,
                    __global const float* dmin, __global const float* dmin_t,
                    __global const float* CAM, __global const float* COL, const int NCOL,
                    __global const uchar* WHERE, __global const float* UV,
                    __global const float* GD,
                    const int W, const int H, const float4 PH, const float SIL,
                    const int STYLE, const float4 PAT, __global const float* tt,
                    __global const float* cmin, __global const float* ctmin, const float4 CS,
                    __global const float* LCOL, const int NLCOL, const float OUTLINE,
                    __global uchar4* out)
{
    const int x = get_global_id(0), y = get_global_id(1);
    if (x >= W || y >= H) return;
    const int i = x + W * y;
    const int s = seg[i];
    const float X = 2.0f * ((float)x + 0.5f) / (float)W - 1.0f;
    const float Y = 2.0f * ((float)y + 0.5f) / (float)H - 1.0f;
    float3 d = (float3)(CAM[9] + X * CAM[12] + Y * CAM[15], CAM[10] + X * CAM[13] + Y * CAM[16],
                        CAM[11] + X * CAM[14] + Y * CAM[17]);
    d = d / VV_SQRT1(DOT3(d, d));
    float4 c = (float4)(255.0f, 255.0f, 255.0f, 0.0f);
    if (s >= 0) {
        const float3 n = LOAD3(nrm, i);
        float ndl = CLAMP01(-DOT3(n, d));
        /* ndl ** shininess, shininess = PH.w an integer-valued float here (default 32) */
        float sp = 1.0f, b = ndl;
        int e = (int)PH.w;
        while (e > 0) { if (e & 1) sp *= b; b *= b; e >>= 1; }
        const float3 base = s < NCOL ? (float3)(COL[3 * s], COL[3 * s + 1], COL[3 * s + 2])
                                     : (NCOL > 0 ? (float3)(0.6f) : (float3)(0.85f, 0.25f, 0.2f));
        const float3 rgb = base * (PH.x + PH.y * ndl) + PH.z * sp;
        c = (float4)(CLAMP01(rgb.x) * 255.0f, CLAMP01(rgb.y) * 255.0f, CLAMP01(rgb.z) * 255.0f,
                     255.0f);
        const float cd = cmin[i], ct = ctmin[i];
        if (cd < 1e37f) {
            const float fp = CAM[26] + CAM[27] * ct;
            const float dsh = tt[i] - ct;
            const float lim = CS.y * (dsh < 0.0f ? -dsh : dsh);
            const float lim2 = CS.z * fp;
            if (CS.z > 0.0f && cd < (lim < lim2 ? lim : lim2))  /* depth shadows */
                c.xyz *= 1.0f - CS.w;
            if (CS.x > 0.0f && cd < CS.x * fp) c.xyz = (float3)(0.0f);  /* inner contours */
        }
    } else if (s != -1) {
        const int k = -2 - s;
        const float3 n = LOAD3(nrm, i);
        float ndl = DOT3(n, d);
        ndl = CLAMP01(ndl < 0.0f ? -ndl : ndl);
        float sp = 1.0f, b = ndl;
        int e = (int)PH.w;
        while (e > 0) { if (e & 1) sp *= b; b *= b; e >>= 1; }
        const float3 base = k < NLCOL ? (float3)(LCOL[3 * k], LCOL[3 * k + 1], LCOL[3 * k + 2])
                                      : (float3)(0.7f);
        float3 rgb = base * (PH.x + PH.y * ndl) + PH.z * sp;
        const int xl = x > 0 ? x - 1 : x, xr = x + 1 < W ? x + 1 : x;
        const int yd = y > 0 ? y - 1 : y, yu = y + 1 < H ? y + 1 : y;
        const int sl = seg[xl + W * y], sr = seg[xr + W * y];
        const int sd = seg[x + W * yd], su = seg[x + W * yu];
        int edge = sl >= 0 || sr >= 0 || sd >= 0 || su >= 0;
        edge = edge || (sl < -1 && sl > s) || (sr < -1 && sr > s) ||
               (sd < -1 && sd > s) || (su < -1 && su > s);
        const float cd = cmin[i];
        if (SIL > 0.0f && cd < 1e37f && cd < SIL * (CAM[26] + CAM[27] * ctmin[i])) edge = 1;
        rgb = edge ? rgb * OUTLINE : rgb;
        c = (float4)(CLAMP01(rgb.x) * 255.0f, CLAMP01(rgb.y) * 255.0f, CLAMP01(rgb.z) * 255.0f,
                     255.0f);
    } else if (SIL > 0.0f) {
        const float dm = dmin[i];
        const float wd = SIL * (CAM[26] + CAM[27] * dmin_t[i]);
        if (dm < 1e37f && dm < wd) c = (float4)(0.0f, 0.0f, 0.0f, 255.0f);
    }
    c = (float4)(VV_FLOOR1(c.x + 0.5f), VV_FLOOR1(c.y + 0.5f),
                 VV_FLOOR1(c.z + 0.5f), c.w);
    if (STYLE >= 0 && s >= 0 && WHERE[s]) {
        __global const float* U = UV;
        const int xl = x > 0 ? x - 1 : x, xr = x + 1 < W ? x + 1 : x;
        const int yd = y > 0 ? y - 1 : y, yu = y + 1 < H ? y + 1 : y;
        float gux, guy, gvx, gvy;
        const int k0 = 2 * i, kl = 2 * (xl + W * y), kr = 2 * (xr + W * y);
        const int kd = 2 * (x + W * yd), ku = 2 * (x + W * yu);
        const float g0x = GD[2 * i], g0y = GD[2 * i + 1];
        const int pl = xl + W * y, pr = xr + W * y, pd = x + W * yd, pu = x + W * yu;
        GRAD1(U, k0, kl, kr, pl, pr, x > 0, x + 1 < W, gux);
        GRAD1(U, k0, kd, ku, pd, pu, y > 0, y + 1 < H, guy);
        GRAD1(U, k0 + 1, kl + 1, kr + 1, pl, pr, x > 0, x + 1 < W, gvx);
        GRAD1(U, k0 + 1, kd + 1, ku + 1, pd, pu, y > 0, y + 1 < H, gvy);
        float gu = VV_SQRT1(gux * gux + guy * guy), gv = VV_SQRT1(gvx * gvx + gvy * gvy);
        gu = gu > 1e-6f ? gu : 1e-6f;
        gv = gv > 1e-6f ? gv : 1e-6f;
        const float u = U[k0], v = U[k0 + 1];
        float fu = u + 0.5f; fu -= VV_FLOOR1(fu); fu -= 0.5f;
        float fv = v + 0.5f; fv -= VV_FLOOR1(fv); fv -= 0.5f;
        const float du = (fu < 0.0f ? -fu : fu) / gu, dv = (fv < 0.0f ? -fv : fv) / gv;
        const float cell = 1.0f / VV_SQRT1(gu * gv);
        const float bri = CLAMP01((c.x + c.y + c.z) / (3.0f * 255.0f));
        float ink, t1, t2;
        if (STYLE == 0) {
            const float lw = PAT.x;
            SMOOTH(lw / 2 - 0.5f, lw / 2 + 0.5f, du, t1);
            SMOOTH(lw / 2 - 0.5f, lw / 2 + 0.5f, dv, t2);
            ink = 1.0f - (t1 < t2 ? t1 : t2);
        } else {
            const float sb = VV_SQRT1(bri);
            const float wc = cell * (1.0f - sb);
            SMOOTH(wc / 2 - 0.5f, wc / 2 + 0.5f, du, t1);
            SMOOTH(wc / 2 - 0.5f, wc / 2 + 0.5f, dv, t2);
            const float cross = 1.0f - (t1 < t2 ? t1 : t2);
            if (STYLE == 1) {
                const float r = cell * VV_SQRT1((1.0f - bri) / 3.14159265f);
                float td;
                SMOOTH(r - 0.5f, r + 0.5f, VV_SQRT1(du * du + dv * dv), td);
                ink = r > cell / 2 ? cross : 1.0f - td;
            } else {
                const float w1 = cell * (1.0f - bri);
                SMOOTH(w1 / 2 - 0.5f, w1 / 2 + 0.5f, du, t1);
                ink = bri < PAT.y ? cross : 1.0f - t1;
            }
        }
        float fade;
        SMOOTH(PAT.z * 0.5f, PAT.z, cell, fade);
        ink = CLAMP01(ink * fade);
        const float a255 = 255.0f * ink;
        /* uint8 truncation as patterns.apply_pattern */
        c.x = (float)(int)(c.x * (1.0f - ink));
        c.y = (float)(int)(c.y * (1.0f - ink));
        c.z = (float)(int)(c.z * (1.0f - ink));
        c.w = c.w > (float)(int)a255 ? c.w : (float)(int)a255;
    }
    out[i] = (uchar4)((uchar)c.x, (uchar)c.y, (uchar)c.z, (uchar)c.w);
}

/* FramePipeline.read: the frame's images in the layout of its ImageData, into mapped host
 * buffers (no host pass): bit k of `flags` writes output k of depth, position (world: local
 * + origin), normal, segment, mask (1 on every hit), guide, U, V (from the interleaved UV),
 * rgba; the outputs not asked for may be any buffer. */
__kernel void frame_out(const int n, const int flags, const float ox, const float oy,
                        const float oz,
                        __global const float* depth_in, __global const float* pos_in,
                        __global const float* nrm_in, __global const int* seg_in,
                        __global const float* guide_in, __global const float* uv_in,
                        __global const uchar4* rgba_in,
                        __global float* depth, __global float* pos, __global float* nrm,
                        __global int* seg, __global uchar* mask, __global float* guide,
                        __global float* U, __global float* V, __global uchar4* rgba)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    if (flags & 1) depth[i] = depth_in[i];
    if (flags & 2) {
        pos[3 * i] = pos_in[3 * i] + ox;
        pos[3 * i + 1] = pos_in[3 * i + 1] + oy;
        pos[3 * i + 2] = pos_in[3 * i + 2] + oz;
    }
    if (flags & 4) {
        nrm[3 * i] = nrm_in[3 * i]; nrm[3 * i + 1] = nrm_in[3 * i + 1];
        nrm[3 * i + 2] = nrm_in[3 * i + 2];
    }
    if (flags & 8) seg[i] = seg_in[i];
    if (flags & 16) mask[i] = (uchar)(seg_in[i] != -1);
    if (flags & 32) { guide[2 * i] = guide_in[2 * i]; guide[2 * i + 1] = guide_in[2 * i + 1]; }
    if (flags & 64) U[i] = uv_in[2 * i];
    if (flags & 128) V[i] = uv_in[2 * i + 1];
    if (flags & 256) rgba[i] = rgba_in[i];
}

/* FramePipeline.composite_textures: what a depth-compositing view (vesselvtk.views'
 * full-viewport quad) shows of the frame, into mapped host buffers: the colour with alpha
 * 255, the depth (the tracer's on the vessels, S4's elsewhere, so a silhouette drawn on a
 * missed ray takes its vessel's) packed into 24 bits of RGB with alpha 255 where the frame
 * shows something (a vessel or ink) and depth 1 elsewhere, and the segment and depth for
 * picking. The packing in double where the device has it (as the numpy it replaces). */
#ifdef VV_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double PACK_T;
#else
typedef float PACK_T;
#endif
__kernel void composite_textures(const int n, __global const int* seg,
                                 __global const float* full, __global const float* traced,
                                 __global const uchar4* rgba, __global int* seg_o,
                                 __global float* depth_o, __global uchar4* color_o,
                                 __global uchar4* packed_o)
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int s = seg[i];
    const float d = s >= 0 ? traced[i] : full[i];
    const uchar4 c = rgba[i];
    const int show = s >= 0 || c.w > 0;
    seg_o[i] = s;
    depth_o[i] = d;
    color_o[i] = (uchar4)(c.x, c.y, c.z, 255);
    PACK_T dd = show ? ((PACK_T)d < (PACK_T)1.0 - (PACK_T)1e-7 ? (PACK_T)d
                                                               : (PACK_T)1.0 - (PACK_T)1e-7)
                     : (PACK_T)1.0;
    dd = dd < (PACK_T)0.0 ? (PACK_T)0.0 : dd;
    const uint q = (uint)rint(dd * (PACK_T)16777215.0);
    packed_o[i] = (uchar4)((uchar)(q >> 16), (uchar)((q >> 8) & 255u), (uchar)(q & 255u),
                           (uchar)(show ? 255 : 0));
}
