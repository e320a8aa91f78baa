// Belkin's one-ring mesh Laplacian (Iglesias & Kimmel, eq. for Delta_s), in double precision.
//
// Two passes over a CSR pattern that the host builds once from the topology:
//   triangle_areas: A(tau) for every triangle (one work-item per triangle);
//   laplacian_rows: one work-item per row i gathers, for every stored entry (i, j), the triangles
//     that contain the edge ij (precomputed list) and writes
//         S_ij = -sum_tau A(tau)/3 * exp(-|v_i - v_j|^2 / (4 s)) / (4 pi s^2)      (j != i)
//         S_ii = -sum_{j != i} S_ij + V_i
//     i.e. S = -Delta_s + diag(V).  Gather only: no atomics, deterministic, bit-for-bit repeatable.
// The exponential is portable_exp below, not the device's exp: the same IEEE operations as the
// NumPy twin (operators.portable_exp), so both backends give the same bits.
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#ifdef __clang__
#define SQRT(x) __builtin_sqrt(x)   // inlined, correctly rounded (see cotangent.cl)
#else
#define SQRT(x) sqrt(x)
#endif

// exp(x) for x <= 0: x = k ln2 + r (Cody-Waite, |r| <= ln2 / 2), a degree-13 Taylor polynomial
// of r (truncation below 1e-17), times 2^k; 0 below -708 (where exp is subnormal).
inline double portable_exp(const double x)
{
    if (!(x >= -708.0)) return 0.0;
    const double k = rint(x * 1.4426950408889634);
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
    return ldexp(p, (int)k);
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

__kernel void laplacian_rows(__global const double *vertices,   // (n, 3)
                             __global const double *areas,      // (m,)
                             __global const int *indptr,        // (n + 1,) CSR row pointers
                             __global const int *indices,       // (nnz,) CSR columns, diagonal included
                             __global const int *entry_ptr,     // (nnz + 1,) into entry_tris
                             __global const int *entry_tris,    // triangles sharing each edge; -1 on the diagonal
                             __global const double *potential,  // (n,) V
                             const int n,
                             const double inv_4s,               // 1 / (4 s)
                             const double scale,                // 1 / (4 pi s^2) / 3
                             __global double *data)             // (nnz,) CSR values
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const double xi = vertices[3 * i], yi = vertices[3 * i + 1], zi = vertices[3 * i + 2];
    double diag = 0.0;
    int diag_pos = -1;
    for (int k = indptr[i]; k < indptr[i + 1]; ++k) {
        const int j = indices[k];
        if (j == i) { diag_pos = k; continue; }
        double area = 0.0;
        for (int p = entry_ptr[k]; p < entry_ptr[k + 1]; ++p) {
            const int t = entry_tris[p];
            if (t >= 0) area += areas[t];
        }
        const double dx = vertices[3 * j] - xi;
        const double dy = vertices[3 * j + 1] - yi;
        const double dz = vertices[3 * j + 2] - zi;
        const double w = area * scale * portable_exp(-(dx * dx + dy * dy + dz * dz) * inv_4s);
        data[k] = -w;
        diag += w;
    }
    if (diag_pos >= 0) data[diag_pos] = diag + potential[i];
}
