/* vv_builtins.h: the PoCL-fast forms of the few built-ins the kernels use, in one place.
 *
 * On PoCL's CPU device OpenCL built-ins such as sqrt() and floor() are out-of-line calls
 * (pocl-facts.md); clang's own built-ins inline to one instruction. The host defines
 * VV_POCL on PoCL (vesselvtk.cl.Runtime.build; VESSELVTK_CL_PORTABLE=1 turns it off), other
 * devices get the plain OpenCL C forms.
 *   VV_SQRT1(x)   square root of a float
 *   VV_SQRT16(v)  square root of each lane of a float16
 *   VV_FLOOR1(x), VV_CEIL1(x)  floor and ceiling of a float
 *   VV_CVT_I16(v), VV_CVT_F16(v)  lane-wise conversions float16 <-> int16 (truncating)
 *   VV_ATOMIC_INC(p), VV_ATOMIC_DEC(p)  relaxed atomic increment / decrement of a global uint
 *   VV_CAMERA_RAY(...)  a pixel's ray from the 18 camera coefficients (render.trace)
 */
#ifndef VV_BUILTINS_H
#define VV_BUILTINS_H

#ifdef VV_POCL
#define VV_SQRT1(v) __builtin_sqrtf(v)
#define VV_SQRT16(v) ((float16)(__builtin_sqrtf((v).s0), __builtin_sqrtf((v).s1), \
    __builtin_sqrtf((v).s2), __builtin_sqrtf((v).s3), __builtin_sqrtf((v).s4), \
    __builtin_sqrtf((v).s5), __builtin_sqrtf((v).s6), __builtin_sqrtf((v).s7), \
    __builtin_sqrtf((v).s8), __builtin_sqrtf((v).s9), __builtin_sqrtf((v).sa), \
    __builtin_sqrtf((v).sb), __builtin_sqrtf((v).sc), __builtin_sqrtf((v).sd), \
    __builtin_sqrtf((v).se), __builtin_sqrtf((v).sf)))
#define VV_FLOOR1(v) __builtin_floorf(v)
#define VV_CEIL1(v) __builtin_ceilf(v)
#define VV_CVT_I16(v) __builtin_convertvector((v), int16)
#define VV_CVT_F16(v) __builtin_convertvector((v), float16)
#define VV_ATOMIC_INC(p) __atomic_fetch_add((p), 1u, __ATOMIC_RELAXED)
#define VV_ATOMIC_DEC(p) __atomic_fetch_sub((p), 1u, __ATOMIC_RELAXED)
#else
#define VV_SQRT1(v) sqrt(v)
#define VV_SQRT16(v) sqrt(v)
#define VV_FLOOR1(v) floor(v)
#define VV_CEIL1(v) ceil(v)
#define VV_CVT_I16(v) convert_int16(v)
#define VV_CVT_F16(v) convert_float16(v)
#define VV_ATOMIC_INC(p) atomic_inc(p)
#define VV_ATOMIC_DEC(p) atomic_dec(p)
#endif

/* The ray of normalised device coordinates (X, Y) in [-1, 1] from the camera coefficients
 * ``cam`` of vesselvtk.camera.camera_coefficients (origin on the near plane cam[0..8],
 * direction cam[9..17], both affine in X, Y; local coordinates): origin (OX, OY, OZ) and
 * unit direction (DX, DY, DZ), of type T (float or float16) with its square root SQRT. */
#define VV_CAMERA_RAY(T, SQRT, cam, X, Y, OX, OY, OZ, DX, DY, DZ)                        \
    const T OX = (cam)[0] + (X) * (cam)[3] + (Y) * (cam)[6];                             \
    const T OY = (cam)[1] + (X) * (cam)[4] + (Y) * (cam)[7];                             \
    const T OZ = (cam)[2] + (X) * (cam)[5] + (Y) * (cam)[8];                             \
    T DX = (cam)[9] + (X) * (cam)[12] + (Y) * (cam)[15];                                 \
    T DY = (cam)[10] + (X) * (cam)[13] + (Y) * (cam)[16];                                \
    T DZ = (cam)[11] + (X) * (cam)[14] + (Y) * (cam)[17];                                \
    { const T _in = 1.0f / SQRT(DX * DX + DY * DY + DZ * DZ);                            \
      DX *= _in; DY *= _in; DZ *= _in; }

#endif /* VV_BUILTINS_H */
