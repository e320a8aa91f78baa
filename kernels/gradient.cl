// Texture gradient norm of Iglesias & Kimmel, per vertex, in one pass, double precision.
//
// For vertex v and each incident triangle (v, u, w) (corners in the triangle's own cyclic order):
//   r_u = (u - v)/|u - v|, r_w = (w - v)/|w - v|, c = r_u . r_w, P = [r_u^T; r_w^T],
//   g = ((I_u - I_v)/|u - v|, (I_w - I_v)/|w - v|),
//   |grad I|^2 = g^T (P P^T)^{-1} g = (g1^2 - 2 c g1 g2 + g2^2) / |r_u x r_w|^2.
// |r_u x r_w|^2 replaces 1 - c^2 (no cancellation for needle triangles). Triangles whose corner
// is degenerate (zero edge or zero angle) are skipped; the vertex value is the plain mean of the
// valid incident triangles' norms (0 when none is valid).
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

__kernel void vertex_gradient_norm(__global const double *vertices,   // (n, 3)
                                   __global const int *triangles,     // (m, 3)
                                   __global const double *intensity,  // (n,)
                                   __global const int *vt_ptr,        // (n + 1,) vertex -> triangle CSR
                                   __global const int *vt_tri,        // incident triangle ids
                                   __global const int *vt_corner,     // corner of the vertex in it (0..2)
                                   const int n,
                                   __global double *out)              // (n,)
{
    const int v = get_global_id(0);
    if (v >= n) return;
    double acc = 0.0;
    int count = 0;
    const double vx = vertices[3 * v], vy = vertices[3 * v + 1], vz = vertices[3 * v + 2];
    const double iv = intensity[v];
    for (int p = vt_ptr[v]; p < vt_ptr[v + 1]; ++p) {
        const int t = vt_tri[p];
        const int c0 = vt_corner[p];
        const int u = triangles[3 * t + (c0 + 1) % 3];
        const int w = triangles[3 * t + (c0 + 2) % 3];
        const double ux = vertices[3 * u] - vx, uy = vertices[3 * u + 1] - vy, uz = vertices[3 * u + 2] - vz;
        const double wx = vertices[3 * w] - vx, wy = vertices[3 * w + 1] - vy, wz = vertices[3 * w + 2] - vz;
        const double lu = sqrt(ux * ux + uy * uy + uz * uz);
        const double lw = sqrt(wx * wx + wy * wy + wz * wz);
        if (!(lu > 0.0) || !(lw > 0.0)) continue;
        const double rux = ux / lu, ruy = uy / lu, ruz = uz / lu;
        const double rwx = wx / lw, rwy = wy / lw, rwz = wz / lw;
        const double c = rux * rwx + ruy * rwy + ruz * rwz;
        const double sx = ruy * rwz - ruz * rwy;
        const double sy = ruz * rwx - rux * rwz;
        const double sz = rux * rwy - ruy * rwx;
        const double s2 = sx * sx + sy * sy + sz * sz;
        if (!(s2 > 0.0)) continue;
        const double g1 = (intensity[u] - iv) / lu;
        const double g2 = (intensity[w] - iv) / lw;
        double q = (g1 * g1 - 2.0 * c * g1 * g2 + g2 * g2) / s2;
        if (q < 0.0) q = 0.0;   // round-off only: the form is positive semi-definite
        acc += sqrt(q);
        count += 1;
    }
    out[v] = count > 0 ? acc / count : 0.0;
}
