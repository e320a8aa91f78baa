// Cotangent (linear finite-element) Laplace-Beltrami stiffness K and lumped mass M, double precision.
//
// Two passes over the CSR pattern that the host builds once from the topology (the texture
// gradient is gradient.cl's: the pipeline takes it of the intensity smoothed with this operator):
//   triangle_cotangents: one pass over the triangles (four per work-item) reads the corners
//     once and writes each triangle's area A and, for each corner c, half the cotangent of the
//     angle there, cot_c / 2 = (e1 . e2) / (4 A) with e1, e2 the two edges leaving the corner.
//     A triangle with 2A <= eps * (longest edge)^2 is degenerate: it contributes nothing to K and M (area
//     and cotangents 0), so K stays a sum of PSD element matrices. The last work-item writes
//     the 0 that the paired rows read for a missing corner (half_cot holds 3 m + 1 values).
//   cotangent_rows: one work-item per row i sums, for every stored entry (i, j), the
//     half-cotangents of the corners opposite the edge ij:
//         K_ij = -sum_{tau ∋ i,j} cot(angle opposite ij in tau) / 2         (j != i)
//         K_ii = -sum_{j != i} K_ij,      M_ii = sum_{tau ∋ i} A(tau) / 3,
//     writes S = K + M diag(V) (diagonal K_ii + M_ii V_i) and the mass M_ii.
//     Where no edge has more than two triangles (paired = 1) each entry holds its two corners
//     (the pad corner 3 m, whose value is 0, for a boundary edge and on the diagonal), so the
//     loops have no branch, which keeps the CPU's loads in flight; otherwise the entry_corner
//     lists give any number of corners per edge. Both add the same terms in the same order
//     (x + 0 = x here: no sum is -0), so they give the same bits as each other and as the
//     NumPy twin.
// Gather only: no atomics, deterministic, bit-for-bit repeatable. Non-manifold edges simply sum
// every incident triangle (the finite-element stiffness of the complex, still PSD).
// sqrt is the compiler's builtin where there is one (clang: llvm.sqrt, the correctly rounded
// instruction; OpenCL's sqrt in double is correctly rounded too), which PoCL inlines instead of
// calling its library; maxima are written as comparisons for the same reason.
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#ifdef __clang__
#define SQRT(x) __builtin_sqrt(x)
#else
#define SQRT(x) sqrt(x)
#endif

// Four triangles per work-item in double4 lanes: PoCL's work-item vectoriser leaves this
// gather-heavy body scalar, and lanes do the arithmetic four at a time (each lane the same IEEE
// operations as one triangle alone, so the bits do not change). The corners are gathered lane by
// lane; a tail of fewer than four triangles repeats the last one in the unused lanes and stores
// only its own.
#define GATHER(arr, idx, stride, off) ((double4)((arr)[(stride) * (idx).x + (off)], \
    (arr)[(stride) * (idx).y + (off)], (arr)[(stride) * (idx).z + (off)], \
    (arr)[(stride) * (idx).w + (off)]))

inline double4 sqrt4(const double4 x)
{
    return (double4)(SQRT(x.x), SQRT(x.y), SQRT(x.z), SQRT(x.w));
}

__kernel void triangle_cotangents(__global const double *vertices,   // (n, 3)
                                  __global const int *triangles,     // (m, 3)
                                  const int m,
                                  const double eps,                  // degeneracy threshold
                                  __global double *half_cot,         // (3 m + 1,) cot / 2 per corner, then 0
                                  __global double *areas)            // (m,)
{   // global size ceil(m / 4) + 1: the last work-item writes the pad corner
    const int g = get_global_id(0);
    const int t0 = 4 * g;
    if (t0 >= m) {
        if (g == (m + 3) / 4) half_cot[3 * m] = 0.0;
        return;
    }
    const int4 t = (int4)(t0, min(t0 + 1, m - 1), min(t0 + 2, m - 1), min(t0 + 3, m - 1));
    const int4 a = (int4)(triangles[3 * t.x], triangles[3 * t.y], triangles[3 * t.z], triangles[3 * t.w]);
    const int4 b = (int4)(triangles[3 * t.x + 1], triangles[3 * t.y + 1], triangles[3 * t.z + 1],
                          triangles[3 * t.w + 1]);
    const int4 c = (int4)(triangles[3 * t.x + 2], triangles[3 * t.y + 2], triangles[3 * t.z + 2],
                          triangles[3 * t.w + 2]);
    const double4 ax = GATHER(vertices, a, 3, 0), ay = GATHER(vertices, a, 3, 1), az = GATHER(vertices, a, 3, 2);
    const double4 bx = GATHER(vertices, b, 3, 0), by = GATHER(vertices, b, 3, 1), bz = GATHER(vertices, b, 3, 2);
    const double4 cx = GATHER(vertices, c, 3, 0), cy = GATHER(vertices, c, 3, 1), cz = GATHER(vertices, c, 3, 2);
    // edge vectors: ab = b - a, ac = c - a, bc = c - b
    const double4 abx = bx - ax, aby = by - ay, abz = bz - az;
    const double4 acx = cx - ax, acy = cy - ay, acz = cz - az;
    const double4 bcx = cx - bx, bcy = cy - by, bcz = cz - bz;
    const double4 nx = aby * acz - abz * acy;
    const double4 ny = abz * acx - abx * acz;
    const double4 nz = abx * acy - aby * acx;
    const double4 cross2 = nx * nx + ny * ny + nz * nz;
    const double4 twice_area = sqrt4(cross2);
    const double4 lab = abx * abx + aby * aby + abz * abz;
    const double4 lac = acx * acx + acy * acy + acz * acz;
    const double4 lbc = bcx * bcx + bcy * bcy + bcz * bcz;
    const double4 dot_a = abx * acx + aby * acy + abz * acz;
    const double4 zero = (double4)(0.0), one = (double4)(1.0);
    const double4 longer = select(lbc, lac, lac > lbc);
    const double4 longest = select(longer, lab, lab > longer);
    const long4 kept = twice_area > eps * longest;
    const double4 inv = 1.0 / (2.0 * select(one, twice_area, kept));   // cot / 2 = dot / (2 |cross|)
    // corner a: edges ab, ac; corner b: edges ba = -ab, bc; corner c: edges ca = -ac, cb = -bc
    const double4 h0 = select(zero, dot_a * inv, kept);
    const double4 h1 = select(zero, -(abx * bcx + aby * bcy + abz * bcz) * inv, kept);
    const double4 h2 = select(zero, (acx * bcx + acy * bcy + acz * bcz) * inv, kept);
    const double4 area = select(zero, 0.5 * twice_area, kept);
    if (t0 + 3 < m) {  // the 12 half-cotangents of four triangles are contiguous
        vstore4((double4)(h0.x, h1.x, h2.x, h0.y), 0, half_cot + 3 * t0);
        vstore4((double4)(h1.y, h2.y, h0.z, h1.z), 0, half_cot + 3 * t0 + 4);
        vstore4((double4)(h2.z, h0.w, h1.w, h2.w), 0, half_cot + 3 * t0 + 8);
        vstore4(area, g, areas);
        return;
    }
    const double hs[12] = {h0.x, h1.x, h2.x, h0.y, h1.y, h2.y, h0.z, h1.z, h2.z, h0.w, h1.w, h2.w};
    const double as[4] = {area.x, area.y, area.z, area.w};
    for (int l = 0; l < m - t0; ++l) {
        half_cot[3 * (t0 + l)] = hs[3 * l];
        half_cot[3 * (t0 + l) + 1] = hs[3 * l + 1];
        half_cot[3 * (t0 + l) + 2] = hs[3 * l + 2];
        areas[t0 + l] = as[l];
    }
}

// Mass of vertex i from its incident triangles, ascending.
inline double ring_mass(const int i, __global const int *vt_ptr, __global const int *vt_tri,
                        __global const double *areas)
{
    double area = 0.0;
    for (int p = vt_ptr[i]; p < vt_ptr[i + 1]; ++p) area += areas[vt_tri[p]];
    return area / 3.0;
}

// Row i's entries from their two corners each, no test in the loop: the diagonal's pair is
// (pad, pad), which adds 0. Returns the sum of the off-diagonal weights.
inline double paired_entries(const int i, __global const double *half_cot,
                             __global const int *indptr, __global const int2 *entry_pairs,
                             __global double *data)
{
    double diag = 0.0;
    const int k1 = indptr[i + 1];
    for (int k = indptr[i]; k < k1; ++k) {
        const int2 c = entry_pairs[k];
        const double w = (0.0 + half_cot[c.x]) + half_cot[c.y];
        data[k] = -w;
        diag += w;
    }
    return diag;
}

// The same from the entry_corner lists, any number of corners per edge; the diagonal's list
// starts with -1 and is skipped.
inline double listed_entries(const int i, __global const double *half_cot,
                             __global const int *indptr, __global const int *entry_ptr,
                             __global const int *entry_corner, __global double *data)
{
    double diag = 0.0;
    for (int k = indptr[i]; k < indptr[i + 1]; ++k) {
        const int p0 = entry_ptr[k], p1 = entry_ptr[k + 1];
        if (entry_corner[p0] < 0) continue;
        double w = 0.0;
        for (int p = p0; p < p1; ++p) w += half_cot[entry_corner[p]];
        data[k] = -w;
        diag += w;
    }
    return diag;
}

__kernel void cotangent_rows(__global const double *half_cot,    // (3 m + 1,)
                             __global const double *areas,       // (m,)
                             __global const int *indptr,         // (n + 1,) CSR row pointers
                             __global const long *diag_pos,      // (n,) each row's diagonal entry
                             const int paired,                   // 1: entry_pairs, 0: the lists
                             __global const int2 *entry_pairs,   // (nnz,) two corners per entry, or a dummy
                             __global const int *entry_ptr,      // (nnz + 1,) into entry_corner
                             __global const int *entry_corner,   // opposite corners 3 t + c; -1 on the diagonal
                             __global const int *vt_ptr,         // (n + 1,) vertex -> triangle CSR
                             __global const int *vt_tri,         // incident triangle ids
                             __global const double *potential,   // (n,) V
                             const int n,
                             __global double *data,              // (nnz,) CSR values of K + M diag(V)
                             __global double *mass)              // (n,) lumped mass M_ii
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const double diag = paired ? paired_entries(i, half_cot, indptr, entry_pairs, data)
                               : listed_entries(i, half_cot, indptr, entry_ptr, entry_corner, data);
    const double mi = ring_mass(i, vt_ptr, vt_tri, areas);
    mass[i] = mi;
    data[diag_pos[i]] = diag + mi * potential[i];
}
