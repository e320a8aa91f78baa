// Texture gradient norm of Iglesias & Kimmel, per vertex, double precision.
//
// For a triangle (v, u, w):
//   r_u = (u - v)/|u - v|, r_w = (w - v)/|w - v|, c = r_u . r_w, P = [r_u^T; r_w^T],
//   g = ((I_u - I_v)/|u - v|, (I_w - I_v)/|w - v|),
//   |grad I|^2 = g^T (P P^T)^{-1} g = (g1^2 - 2 c g1 g2 + g2^2) / |r_u x r_w|^2.
// This is the norm of the gradient of the linear interpolant of I on the triangle: the same at
// each of its corners, so it is computed once per triangle (at its first corner) and the
// vertex value is the area-weighted mean over the valid triangles of its one-ring (0 when none
// is valid): a distribution over the surface, not over the triangles. |r_u x r_w|^2 replaces 1 - c^2 (no cancellation for needle triangles); a triangle
// with a zero edge or zero angle is invalid (-1).
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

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
    const double lu = sqrt(ux * ux + uy * uy + uz * uz);
    const double lw = sqrt(wx * wx + wy * wy + wz * wz);
    if (!(lu > 0.0) || !(lw > 0.0)) { out[t] = -1.0; area[t] = 0.0; return; }
    const double rux = ux / lu, ruy = uy / lu, ruz = uz / lu;
    const double rwx = wx / lw, rwy = wy / lw, rwz = wz / lw;
    const double c = rux * rwx + ruy * rwy + ruz * rwz;
    const double sx = ruy * rwz - ruz * rwy;
    const double sy = ruz * rwx - rux * rwz;
    const double sz = rux * rwy - ruy * rwx;
    const double s2 = sx * sx + sy * sy + sz * sz;
    if (!(s2 > 0.0)) { out[t] = -1.0; area[t] = 0.0; return; }
    area[t] = 0.5 * lu * lw * sqrt(s2);
    const double iv = intensity[v];
    const double g1 = (intensity[u] - iv) / lu;
    const double g2 = (intensity[w] - iv) / lw;
    double q = (g1 * g1 - 2.0 * c * g1 * g2 + g2 * g2) / s2;
    if (q < 0.0) q = 0.0;   // round-off only: the form is positive semi-definite
    out[t] = sqrt(q);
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
