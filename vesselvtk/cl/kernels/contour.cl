/* contour.cl -- marching cubes on the device, over the cells of 4^3 voxels that can hold the
 * surface (vesselvtk/cl/contour.py), with VTK's case table (mc_cases.h) so that the
 * triangles are those of vtkFlyingEdges3D: the same cube cases, the same vertex on each
 * edge (linear interpolation of the iso-value), the same winding.
 *
 * Scalars: one float a voxel, x fastest (index x + nx (y + ny z)). A processed cell
 * (procs[i] = cx, cy, cz) covers the voxels 4 cx .. 4 cx + 3 (and y, z); work-item g is
 * voxel (g & 3, g >> 2 & 3, g >> 4 & 3) of processed cell g >> 6. Voxel v owns the three
 * grid edges from v to v + x, v + y, v + z (bit a of its edge mask: the edge crosses the
 * iso-value, one end >= iso, the other below) and the cube whose lowest corner it is.
 * cellmap[cell] is the processed index of a grid cell, or -1: the host processes every cell
 * that a cube touching a marked cell can start in (the marked cells and their neighbours at
 * -1 in each axis), where the marked cells are those holding values at or above iso, or
 * those holding values below it (a crossing edge or a cube with triangles has a corner on
 * each side), so every owner of a crossing edge is processed. mc_mark finds them.
 *
 *   mc_classify: a row of 4 voxels (items 4 w .. 4 w + 3) a work-item: info[g] = edge
 *                mask | case << 3 per voxel, vcount[w] = the row's crossing edges,
 *                tcount[w] = the triangles of its cubes (MC_NTRI[case]).
 *   (host: exclusive scans of vcount and tcount -> voff, toff per row; the totals)
 *   mc_emit:     a row a work-item: the vertices of each voxel's crossing edges in order
 *                from voff[w] (a voxel's: the row's offset, the lanes before it, its own
 *                set mask bits below the axis), position p = v + t e_a with t = (iso - f(v)) /
 *                (f(v + e_a) - f(v)) in grid-local coordinates (voxel (i, j, k) at
 *                (i hx, j hy, k hz)), normal = -grad f there (central differences at both
 *                ends, one-sided at the grid's faces, linearly interpolated, unit): it points
 *                to lower values, out of the surface of a field larger inside; and the
 *                triangles of its cubes from toff[w], each edge's vertex found from its
 *                owner.
 */
#include "mc_cases.h"
#include "vv_builtins.h"

#define MC_VOXEL(g)                                                                     \
    const int4 pc_ = procs[(g) >> 6];                                                   \
    const int x = 4 * pc_.x + ((g) & 3), y = 4 * pc_.y + (((g) >> 2) & 3);             \
    const int z = 4 * pc_.z + (((g) >> 4) & 3);                                         \
    const long at = x + (long)nx * (y + (long)ny * z);

/* one work-item: the 4 voxels of a row of a processed cell (work-item w: cell w >> 4, row
 * y = 4 cy + (w & 3), z = 4 cz + (w >> 2 & 3)), as int4 lanes; their items are 4w .. 4w + 3.
 * The grid's last cells may be partial (dims need not be multiples of 4): lanes past nx,
 * rows past ny or nz get nothing; the loads are clamped to the row (hi: the last voxel's
 * offset in it). */
#define MC_ROW(AT, OK, OUT, NEXT) do {                                                  \
    const long r_ = (OK) ? (AT) : at0;                                                  \
    const float4 v_ = (float4)(f[r_], f[r_ + (hi < 1 ? hi : 1)],                         \
                               f[r_ + (hi < 2 ? hi : 2)], f[r_ + (hi < 3 ? hi : 3)]);   \
    OUT = (OK) ? (v_ >= iso) & 1 : (int4)(0);                                           \
    const int n_ = (OK) && hi >= 4 ? f[r_ + 4] >= iso : 0;                              \
    NEXT = (int4)(OUT.s123, n_);                                                        \
} while (0)

__kernel void mc_classify(__global const float* f, __global const int4* procs,
                          const int nitems, const int nx, const int ny, const int nz,
                          const float iso, __global ushort4* info, __global uint* vcount,
                          __global uint* tcount)
{
    const int w = get_global_id(0);
    if (4 * w >= nitems) return;
    const int4 pc = procs[w >> 4];
    const int x = 4 * pc.x, y = 4 * pc.y + (w & 3), z = 4 * pc.z + ((w >> 2) & 3);
    if (y >= ny || z >= nz) {
        info[w] = (ushort4)(0); vcount[w] = 0; tcount[w] = 0;
        return;
    }
    const long sy = nx, sz = (long)nx * ny;
    const long at0 = x + (long)nx * (y + (long)ny * z);
    const int hi = nx - 1 - x;                 /* >= 0: lanes 0 .. min(3, hi) are voxels */
    const int iy = y + 1 < ny, iz = z + 1 < nz;
    /* corner bits: b = this row, bx = the row shifted by +x (the last lane's +x neighbour
     * is the next cell's first voxel) */
    int4 b, bx, by, bxy, bz, bxz, byz, bxyz;
    MC_ROW(at0, 1, b, bx);
    MC_ROW(at0 + sy, iy, by, bxy);
    MC_ROW(at0 + sz, iz, bz, bxz);
    MC_ROW(at0 + sy + sz, iy && iz, byz, bxyz);
    const int4 lane = (int4)(0, 1, 2, 3);
    const int4 vox = (lane <= hi) & 1;         /* the lane is a voxel of the grid */
    const int4 hasx = (lane < hi) & 1;         /* ... with a +x neighbour */
    const int4 ex = (b != bx) & hasx, ey = iy ? (b != by) & vox : (int4)(0);
    const int4 ez = iz ? (b != bz) & vox : (int4)(0);
    const int4 mask = ex | (ey << 1) | (ez << 2);
    int4 cs = b | (bx << 1) | (by << 2) | (bxy << 3) | (bz << 4) | (bxz << 5) | (byz << 6)
            | (bxyz << 7);
    cs = (iy && iz) ? (hasx != 0 ? cs : (int4)(0)) : (int4)(0);
    info[w] = convert_ushort4(mask | (cs << 3));
    const int4 nv = ex + ey + ez;
    vcount[w] = (uint)(nv.x + nv.y + nv.z + nv.w);
    tcount[w] = (uint)(MC_NTRI[cs.x] + MC_NTRI[cs.y] + MC_NTRI[cs.z] + MC_NTRI[cs.w]);
}

/* per cell of 4^3 voxels: 1 where it holds a voxel below iso (BELOW) or at or above it
 * (the cells to give marching_cubes: those of the rarer side) */
__kernel void mc_mark(__global const float* f, const int nx, const int ny, const int nz,
                      const int ncx, const int ncy, const int ncz, const float iso,
                      const int below, __global uchar* mark)
{
    const int c = get_global_id(0);
    if (c >= ncx * ncy * ncz) return;
    const int cx = c % ncx, cy = (c / ncx) % ncy, cz = c / (ncx * ncy);
    const int x0 = 4 * cx, y0 = 4 * cy, z0 = 4 * cz;
    const int x1 = x0 + 4 < nx ? x0 + 4 : nx, y1 = y0 + 4 < ny ? y0 + 4 : ny;
    const int z1 = z0 + 4 < nz ? z0 + 4 : nz;
    int hit = 0;
    if (x1 - x0 == 4 && y1 - y0 == 4 && z1 - z0 == 4) {   /* a whole cell: fixed trip counts */
        for (int k = 0; k < 16; ++k) {
            const long r = x0 + (long)nx * (y0 + (k & 3) + (long)ny * (z0 + (k >> 2)));
            const float4 v = (float4)(f[r], f[r + 1], f[r + 2], f[r + 3]);
            const int4 m = below ? v < iso : v >= iso;
            hit |= m.x | m.y | m.z | m.w;
        }
    } else {
        for (int z = z0; z < z1; ++z)
            for (int y = y0; y < y1; ++y) {
                const long r = (long)nx * (y + (long)ny * z);
                for (int x = x0; x < x1; ++x) hit |= below ? f[r + x] < iso : f[r + x] >= iso;
            }
    }
    mark[c] = (uchar)(hit != 0);
}

/* grad f at voxel (X, Y, Z) (index AT), central differences, one-sided on the faces */
#define MC_GRAD(X, Y, Z, AT, GX, GY, GZ) do {                                           \
    const long lo_x = (X) > 0 ? 1 : 0, hi_x = (X) + 1 < nx ? 1 : 0;                     \
    const long lo_y = (Y) > 0 ? sy : 0, hi_y = (Y) + 1 < ny ? sy : 0;                   \
    const long lo_z = (Z) > 0 ? sz : 0, hi_z = (Z) + 1 < nz ? sz : 0;                   \
    GX = (f[(AT) + hi_x] - f[(AT) - lo_x]) / ((float)((hi_x + lo_x)) * hx);            \
    GY = (f[(AT) + hi_y] - f[(AT) - lo_y]) / ((float)((hi_y + lo_y) / sy) * hy);       \
    GZ = (f[(AT) + hi_z] - f[(AT) - lo_z]) / ((float)((hi_z + lo_z) / sz) * hz);       \
} while (0)

/* the number of crossing edges of an edge mask (3 bits) */
#define MC_NV(M) (((M) & 1) + (((M) >> 1) & 1) + ((M) >> 2))

__kernel void mc_emit(__global const float* f, __global const int4* procs, const int nitems,
                      const int nx, const int ny, const int nz, const float iso,
                      const float hx, const float hy, const float hz,
                      __global const int* cellmap, const int ncx, const int ncy,
                      __global const ushort* info, __global const uint* voff,
                      __global const uint* toff, __global float* pos, __global float* nrm,
                      __global int* tri)
{
    const int w = get_global_id(0);            /* a row: items 4 w .. 4 w + 3 */
    if (4 * w >= nitems) return;
    if (voff[w + 1] == voff[w] && toff[w + 1] == toff[w]) return;
    const long sy = nx, sz = (long)nx * ny;
    uint o = voff[w], t0 = toff[w];
    for (int l = 0; l < 4; ++l) {
        const int g = 4 * w + l;
        const int inf = info[g];
        const int mask = inf & 7, cs = inf >> 3;
        const int nt = MC_NTRI[cs];
        if (!mask && !nt) continue;
        MC_VOXEL(g)
        if (mask) {
            const float f0 = f[at];
            float g0x, g0y, g0z;
            MC_GRAD(x, y, z, at, g0x, g0y, g0z);
            for (int a = 0; a < 3; ++a) {
                if (!((mask >> a) & 1)) continue;
                const int x1 = x + (a == 0), y1 = y + (a == 1), z1 = z + (a == 2);
                const long at1 = at + (a == 0 ? 1 : (a == 1 ? sy : sz));
                const float f1 = f[at1];
                const float t = (iso - f0) / (f1 - f0);
                float g1x, g1y, g1z;
                MC_GRAD(x1, y1, z1, at1, g1x, g1y, g1z);
                const float gx = g0x + t * (g1x - g0x), gy = g0y + t * (g1y - g0y);
                const float gz = g0z + t * (g1z - g0z);
                const float gn = VV_SQRT1(gx * gx + gy * gy + gz * gz);
                const float s = gn > 0.0f ? -1.0f / gn : 0.0f;
                pos[3 * o] = (x + (a == 0) * t) * hx;
                pos[3 * o + 1] = (y + (a == 1) * t) * hy;
                pos[3 * o + 2] = (z + (a == 2) * t) * hz;
                nrm[3 * o] = gx * s;
                nrm[3 * o + 1] = gy * s;
                nrm[3 * o + 2] = gz * s;
                ++o;
            }
        }
        for (int k = 0; k < 3 * nt; ++k) {
            const uchar4 e = MC_EDGE[MC_TRI[cs][k]];
            const int ox = x + e.x, oy = y + e.y, oz = z + e.z;
            const int pi = cellmap[(ox >> 2) + ncx * ((oy >> 2) + ncy * (oz >> 2))];
            const int og = (pi << 6) | (ox & 3) | ((oy & 3) << 2) | ((oz & 3) << 4);
            /* the owner's vertex: its row's offset, the vertices of the lanes before it in
             * the row, its own edges before axis e.w */
            uint v = voff[og >> 2];
            for (int q = og & ~3; q < og; ++q) v += MC_NV(info[q] & 7);
            const int before = info[og] & ((1 << e.w) - 1);
            tri[3 * t0 + k] = (int)(v + (before & 1) + (before >> 1));
        }
        t0 += nt;
    }
}
