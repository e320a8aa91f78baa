// Texture gradient norm of Iglesias & Kimmel, per vertex, double precision.
//
// For a triangle (v, u, w) with edges e_u = u - v, e_w = w - v and intensity differences
// d_u = I_u - I_v, d_w = I_w - I_v, the paper's g^T (P P^T)^{-1} g (P the unit edge directions,
// g the directional derivatives) is, multiplied through by |e_u|^2 |e_w|^2,
//   |grad I|^2 = (d_u^2 |e_w|^2 - 2 d_u d_w (e_u . e_w) + d_w^2 |e_u|^2) / |e_u x e_w|^2:
// no square roots of lengths and one division. It is the norm of the gradient of the linear
// interpolant of I on the triangle, the same at each corner, so it is computed once per
// triangle, and the vertex value is the area-weighted mean over the valid triangles of its
// one-ring (0 when none is valid): a distribution over the surface, not over the triangles.
// A triangle with |e_u x e_w| = 0 (a zero edge or a zero angle) is invalid (-1).
// cotangent.cl computes the same quantity with the same operations (bit for bit).
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#ifdef __clang__
#define SQRT(x) __builtin_sqrt(x)   // inlined, correctly rounded (see cotangent.cl)
#else
#define SQRT(x) sqrt(x)
#endif

__kernel void triangle_gradient_norm(__global const double *vertices,   // (n, 3)
                                     __global const int *triangles,     // (m, 3)
                                     __global const double *intensity,  // (n,)
                                     const int m,
                                     __global double *out,              // (m,), -1 when invalid
                                     __global double *area)             // (m,) triangle areas
{
    const int t = get_global_id(0);
    if (t >= m) return;
    const int v = triangles[3 * t], u = triangles[3 * t + 1], w = triangles[3 * t + 2];
    const double vx = vertices[3 * v], vy = vertices[3 * v + 1], vz = vertices[3 * v + 2];
    const double ux = vertices[3 * u] - vx, uy = vertices[3 * u + 1] - vy, uz = vertices[3 * u + 2] - vz;
    const double wx = vertices[3 * w] - vx, wy = vertices[3 * w + 1] - vy, wz = vertices[3 * w + 2] - vz;
    const double luu = ux * ux + uy * uy + uz * uz;
    const double lww = wx * wx + wy * wy + wz * wz;
    const double dot = ux * wx + uy * wy + uz * wz;
    const double nx = uy * wz - uz * wy;
    const double ny = uz * wx - ux * wz;
    const double nz = ux * wy - uy * wx;
    const double cross2 = nx * nx + ny * ny + nz * nz;
    if (!(cross2 > 0.0)) { out[t] = -1.0; area[t] = 0.0; return; }
    const double iv = intensity[v];
    const double du = intensity[u] - iv;
    const double dw = intensity[w] - iv;
    double q = (du * du * lww - 2.0 * du * dw * dot + dw * dw * luu) / cross2;
    if (q < 0.0) q = 0.0;   // round-off only: the form is positive semi-definite
    out[t] = SQRT(q);
    area[t] = 0.5 * SQRT(cross2);
}

__kernel void vertex_mean_norm(__global const int *vt_ptr,       // (n + 1,) vertex -> triangle CSR
                               __global const int *vt_tri,       // incident triangle ids
                               __global const double *tri_norm,  // (m,) from triangle_gradient_norm
                               __global const double *tri_area,  // (m,) from triangle_gradient_norm
                               const int n,
                               __global double *out)             // (n,)
{
    const int v = get_global_id(0);
    if (v >= n) return;
    double acc = 0.0;
    double weight = 0.0;
    for (int p = vt_ptr[v]; p < vt_ptr[v + 1]; ++p) {
        const int t = vt_tri[p];
        const double g = tri_norm[t];
        if (g >= 0.0) { acc += g * tri_area[t]; weight += tri_area[t]; }
    }
    out[v] = weight > 0.0 ? acc / weight : 0.0;
}
