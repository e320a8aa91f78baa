// Cotangent (linear finite-element) Laplace-Beltrami stiffness K and lumped mass M, double precision.
//
// Two passes over the CSR pattern that the host builds once from the topology; the texture
// gradient (gradient.cl's formula) rides along when an intensity is given (with_gradient = 1):
//   triangle_cotangents: one work-item per triangle reads its corners once and writes its area A
//     and, for each corner c, half the cotangent of the angle there, cot_c / 2 = (e1 . e2) / (4 A)
//     with e1, e2 the two edges leaving the corner; with the gradient also the norm of the
//     gradient of the linear interpolant of I and the weight it is averaged with. A triangle
//     with 2A <= eps * (longest edge)^2 is degenerate: it contributes nothing to K and M (area
//     and cotangents 0), so K stays a sum of PSD element matrices.
//   cotangent_rows: one work-item per row i sums, for every stored entry (i, j), the
//     half-cotangents of the corners opposite the edge ij (the topology's entry_corner lists
//     their flat indices 3 t + c, so no triangle is looked up):
//         K_ij = -sum_{tau ∋ i,j} cot(angle opposite ij in tau) / 2         (j != i)
//         K_ii = -sum_{j != i} K_ij,      M_ii = sum_{tau ∋ i} A(tau) / 3,
//     writes S = K + M diag(V) (diagonal K_ii + M_ii V_i) and the mass M_ii, and in the same
//     loop over the incident triangles the area-weighted mean gradient norm of the vertex.
// Gather only: no atomics, deterministic, bit-for-bit repeatable. Non-manifold edges simply sum
// every incident triangle (the finite-element stiffness of the complex, still PSD).
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

__kernel void triangle_cotangents(__global const double *vertices,   // (n, 3)
                                  __global const int *triangles,     // (m, 3)
                                  const int m,
                                  const double eps,                  // degeneracy threshold
                                  const int with_gradient,           // 1: intensity is read
                                  __global const double *intensity,  // (n,) or a dummy
                                  __global double *half_cot,         // (3 m,) cot / 2 per corner
                                  __global double *areas,            // (m,)
                                  __global double *tri_grad,         // (m,) |grad I|, -1 invalid
                                  __global double *grad_area)        // (m,) its averaging weight
{
    const int t = get_global_id(0);
    if (t >= m) return;
    const int a = triangles[3 * t], b = triangles[3 * t + 1], c = triangles[3 * t + 2];
    const double ax = vertices[3 * a], ay = vertices[3 * a + 1], az = vertices[3 * a + 2];
    const double bx = vertices[3 * b], by = vertices[3 * b + 1], bz = vertices[3 * b + 2];
    const double cx = vertices[3 * c], cy = vertices[3 * c + 1], cz = vertices[3 * c + 2];
    // edge vectors: ab = b - a, ac = c - a, bc = c - b
    const double abx = bx - ax, aby = by - ay, abz = bz - az;
    const double acx = cx - ax, acy = cy - ay, acz = cz - az;
    const double bcx = cx - bx, bcy = cy - by, bcz = cz - bz;
    const double nx = aby * acz - abz * acy;
    const double ny = abz * acx - abx * acz;
    const double nz = abx * acy - aby * acx;
    const double cross2 = nx * nx + ny * ny + nz * nz;
    const double twice_area = sqrt(cross2);
    const double lab = abx * abx + aby * aby + abz * abz;
    const double lac = acx * acx + acy * acy + acz * acz;
    const double lbc = bcx * bcx + bcy * bcy + bcz * bcz;
    const double dot_a = abx * acx + aby * acy + abz * acz;
    if (with_gradient) {  // gradient.cl's triangle_gradient_norm, the same operations
        if (!(cross2 > 0.0)) {
            tri_grad[t] = -1.0; grad_area[t] = 0.0;
        } else {
            const double iv = intensity[a];
            const double du = intensity[b] - iv;
            const double dw = intensity[c] - iv;
            double q = (du * du * lac - 2.0 * du * dw * dot_a + dw * dw * lab) / cross2;
            if (q < 0.0) q = 0.0;   // round-off only: the form is positive semi-definite
            tri_grad[t] = sqrt(q);
            grad_area[t] = 0.5 * twice_area;
        }
    }
    const double longest = fmax(lab, fmax(lac, lbc));
    if (!(twice_area > eps * longest)) {
        half_cot[3 * t] = 0.0; half_cot[3 * t + 1] = 0.0; half_cot[3 * t + 2] = 0.0;
        areas[t] = 0.0;
        return;
    }
    const double inv = 1.0 / (2.0 * twice_area);   // cot / 2 = dot / (2 |cross|)
    // corner a: edges ab, ac; corner b: edges ba = -ab, bc; corner c: edges ca = -ac, cb = -bc
    half_cot[3 * t] = dot_a * inv;
    half_cot[3 * t + 1] = -(abx * bcx + aby * bcy + abz * bcz) * inv;
    half_cot[3 * t + 2] = (acx * bcx + acy * bcy + acz * bcz) * inv;
    areas[t] = 0.5 * twice_area;
}

__kernel void cotangent_rows(__global const double *half_cot,    // (3 m,)
                             __global const double *areas,       // (m,)
                             __global const int *indptr,         // (n + 1,) CSR row pointers
                             __global const int *indices,        // (nnz,) CSR columns, diagonal included
                             __global const int *entry_ptr,      // (nnz + 1,) into entry_corner
                             __global const int *entry_corner,   // opposite corners 3 t + c; -1 on the diagonal
                             __global const int *vt_ptr,         // (n + 1,) vertex -> triangle CSR
                             __global const int *vt_tri,         // incident triangle ids
                             __global const double *potential,   // (n,) V
                             const int n,
                             const int with_gradient,
                             __global const double *tri_grad,    // (m,) or a dummy
                             __global const double *grad_area,   // (m,) or a dummy
                             __global double *data,              // (nnz,) CSR values of K + M diag(V)
                             __global double *mass,              // (n,) lumped mass M_ii
                             __global double *grad)              // (n,) mean |grad I|, or a dummy
{
    const int i = get_global_id(0);
    if (i >= n) return;
    double diag = 0.0;
    int diag_pos = -1;
    for (int k = indptr[i]; k < indptr[i + 1]; ++k) {
        const int p0 = entry_ptr[k], p1 = entry_ptr[k + 1];
        if (entry_corner[p0] < 0) { diag_pos = k; continue; }
        double w = 0.0;
        for (int p = p0; p < p1; ++p) w += half_cot[entry_corner[p]];
        data[k] = -w;
        diag += w;
    }
    double area = 0.0, acc = 0.0, weight = 0.0;
    for (int p = vt_ptr[i]; p < vt_ptr[i + 1]; ++p) {
        const int t = vt_tri[p];
        area += areas[t];
        if (with_gradient) {
            const double g = tri_grad[t];
            if (g >= 0.0) { acc += g * grad_area[t]; weight += grad_area[t]; }
        }
    }
    const double mi = area / 3.0;
    mass[i] = mi;
    if (diag_pos >= 0) data[diag_pos] = diag + mi * potential[i];
    if (with_gradient) grad[i] = weight > 0.0 ? acc / weight : 0.0;
}
