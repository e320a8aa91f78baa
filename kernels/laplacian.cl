// Belkin's one-ring mesh Laplacian (Iglesias & Kimmel, eq. for Delta_s), in double precision.
//
// Three passes over a CSR pattern that the host builds once from the topology:
//   triangle_areas: A(tau) for every triangle (one work-item per triangle);
//   belkin_edges: one work-item per row i takes its edges to j > i, sums the areas of the
//     triangles that contain each (precomputed list) and evaluates one exponential per edge,
//         w_ij = sum_tau A(tau)/3 * exp(-|v_i - v_j|^2 / (4 s)) / (4 pi s^2)
//   belkin_rows: one work-item per row i reads the weights of all its edges and writes
//         S_ij = -w_ij (j != i),      S_ii = sum_{j != i} w_ij + V_i
//     i.e. S = -Delta_s + diag(V).  Gather only: no atomics, deterministic, bit-for-bit repeatable.
// The exponential is portable_exp below, not the device's exp: the same IEEE operations as the
// NumPy twin (operators.portable_exp), so both backends give the same bits.
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#ifdef __clang__
#define SQRT(x) __builtin_sqrt(x)   // inlined, correctly rounded (see cotangent.cl)
#define RINT(x) __builtin_rint(x)   // inlined, to nearest even as rint
#else
#define SQRT(x) sqrt(x)
#define RINT(x) rint(x)
#endif

// exp(x) for x <= 0: x = k ln2 + r (Cody-Waite, |r| <= ln2 / 2), a degree-13 Taylor polynomial
// of r (truncation below 1e-17), times 2^k; 0 below -708 (where exp is subnormal). Here
// -1021 <= k <= 0 and p is near 1, so p 2^k is a normal number: the product by 2^k built from
// its exponent bits is exact, as ldexp is, without PoCL's library calls (rint is the builtin).
inline double portable_exp(const double x)
{
    if (!(x >= -708.0)) return 0.0;
    const double k = RINT(x * 1.4426950408889634);
    const double r = (x - k * 6.93147180369123816490e-01) - k * 1.90821492927058770002e-10;
    double p = 1.6059043836821613e-10;
    p = p * r + 2.08767569878681e-09;
    p = p * r + 2.505210838544172e-08;
    p = p * r + 2.755731922398589e-07;
    p = p * r + 2.7557319223985893e-06;
    p = p * r + 2.48015873015873e-05;
    p = p * r + 0.0001984126984126984;
    p = p * r + 0.001388888888888889;
    p = p * r + 0.008333333333333333;
    p = p * r + 0.041666666666666664;
    p = p * r + 0.16666666666666666;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    return p * as_double((long)((int)k + 1023) << 52);
}

__kernel void triangle_areas(__global const double *vertices,   // (n, 3)
                             __global const int *triangles,     // (m, 3)
                             const int m,
                             __global double *areas)            // (m,)
{
    const int t = get_global_id(0);
    if (t >= m) return;
    const int a = triangles[3 * t], b = triangles[3 * t + 1], c = triangles[3 * t + 2];
    const double e1x = vertices[3 * b] - vertices[3 * a];
    const double e1y = vertices[3 * b + 1] - vertices[3 * a + 1];
    const double e1z = vertices[3 * b + 2] - vertices[3 * a + 2];
    const double e2x = vertices[3 * c] - vertices[3 * a];
    const double e2y = vertices[3 * c + 1] - vertices[3 * a + 1];
    const double e2z = vertices[3 * c + 2] - vertices[3 * a + 2];
    const double cx = e1y * e2z - e1z * e2y;
    const double cy = e1z * e2x - e1x * e2z;
    const double cz = e1x * e2y - e1y * e2x;
    areas[t] = 0.5 * SQRT(cx * cx + cy * cy + cz * cz);
}

// A corner is opposite exactly one edge, so the first corner in an entry's list (the same list
// for (i, j) and (j, i): the triangles that contain the edge) names the undirected edge.
__kernel void belkin_edges(__global const double *vertices,   // (n, 3)
                           __global const double *areas,      // (m,)
                           __global const int *indptr,        // (n + 1,) CSR row pointers
                           __global const int *indices,       // (nnz,) CSR columns, sorted
                           __global const long *diag_pos,     // (n,) each row's diagonal entry
                           __global const int *entry_ptr,     // (nnz + 1,) into entry_tris
                           __global const int *entry_tris,    // triangles sharing each edge
                           __global const int *entry_corner,  // beside entry_tris: the opposite corners
                           const int n,
                           const double inv_4s,               // 1 / (4 s)
                           const double scale,                // 1 / (4 pi s^2) / 3
                           __global double *edge_weight)      // (3 m,) at each edge's first corner
{   // row i weighs its edges to j > i: the entries after its diagonal
    const int i = get_global_id(0);
    if (i >= n) return;
    const double xi = vertices[3 * i], yi = vertices[3 * i + 1], zi = vertices[3 * i + 2];
    const int k1 = indptr[i + 1];
    for (int k = (int)diag_pos[i] + 1; k < k1; ++k) {
        const int j = indices[k];
        const int p0 = entry_ptr[k], p1 = entry_ptr[k + 1];
        double area = 0.0;
        for (int p = p0; p < p1; ++p) area += areas[entry_tris[p]];
        const double dx = vertices[3 * j] - xi;
        const double dy = vertices[3 * j + 1] - yi;
        const double dz = vertices[3 * j + 2] - zi;
        edge_weight[entry_corner[p0]] =
            area * scale * portable_exp(-(dx * dx + dy * dy + dz * dz) * inv_4s);
    }
}

__kernel void belkin_rows(__global const int *indptr,        // (n + 1,) CSR row pointers
                          __global const long *diag_pos,     // (n,) each row's diagonal entry
                          __global const int *entry_ptr,     // (nnz + 1,) into entry_corner
                          __global const int *entry_corner,  // opposite corners of each entry
                          __global const double *edge_weight,  // (3 m,) from belkin_edges
                          __global const double *potential,  // (n,) V
                          const int n,
                          __global double *data)             // (nnz,) CSR values
{   // from row j the differences change sign and their squares do not: one weight serves both
    const int i = get_global_id(0);
    if (i >= n) return;
    const int d = (int)diag_pos[i];
    double diag = 0.0;
    for (int k = indptr[i]; k < d; ++k) {
        const double w = edge_weight[entry_corner[entry_ptr[k]]];
        data[k] = -w;
        diag += w;
    }
    const int k1 = indptr[i + 1];
    for (int k = d + 1; k < k1; ++k) {
        const double w = edge_weight[entry_corner[entry_ptr[k]]];
        data[k] = -w;
        diag += w;
    }
    data[d] = diag + potential[i];
}
