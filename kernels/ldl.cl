// Solve A X = B with a QDLDL factor P A P^T = L D L^T (L unit lower triangular), for a block of
// right-hand sides, double precision.
//
// The right-hand sides are stored row by row in chunks of 8 columns (double8): row i of chunk w
// is B[c * i + w], c chunks in all. One work-item per chunk runs the whole solve for its 8
// columns; the rows of the solution it keeps in X, the same layout:
//   forward,  L y = P b:   y_i = b_p(i) - sum_{k < i} L_ik y_k      (L by rows: Rp, Ri, Rx)
//   diagonal and backward, L^T x = D^-1 y:
//                          x_j = y_j / d_j - sum_{k > j} L_kj x_k   (L by columns: Lp, Li, Lx)
//   scatter,  X = P^T x:   Y[p(j)] = x_j.
// Both triangular passes gather (the sums are held in registers, no scatter). Each sum runs in
// ascending k, the order of QDLDL's own solve (its forward pass scatters column by column, which
// subtracts from each y_i in ascending k), and D^-1 is applied before the backward sums as there:
// every column equals QDLDL's solve of it bit for bit (tests/test_fast_eigen.py).
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

__kernel void ldl_solve(const int n,
                        const int c,                      // chunks of 8 right-hand sides
                        __global const int *Rp,           // (n + 1,) L by rows (CSR)
                        __global const int *Ri,
                        __global const double *Rx,
                        __global const int *Lp,           // (n + 1,) L by columns (CSC)
                        __global const int *Li,
                        __global const double *Lx,
                        __global const double *dinv,      // (n,) 1 / d
                        __global const int *perm,         // (n,) row i of P A P^T: row perm[i] of A
                        __global const double8 *B,        // (n, c) right-hand sides
                        __global double8 *X,              // (n, c) work space
                        __global double8 *Y)              // (n, c) solution
{
    const int w = get_global_id(0);
    if (w >= c) return;
    for (int i = 0; i < n; ++i) {
        double8 acc = B[c * perm[i] + w];
        for (int k = Rp[i]; k < Rp[i + 1]; ++k) acc -= Rx[k] * X[c * Ri[k] + w];
        X[c * i + w] = acc;
    }
    for (int j = n - 1; j >= 0; --j) {
        double8 acc = X[c * j + w] * dinv[j];
        for (int k = Lp[j]; k < Lp[j + 1]; ++k) acc -= Lx[k] * X[c * Li[k] + w];
        X[c * j + w] = acc;
        Y[c * perm[j] + w] = acc;
    }
}

// The same solve from L by columns only (one copy of the factor on the device, half the memory
// of ldl_solve's two): the forward pass scatters column by column, as QDLDL's own forward solve
// does (each y_i gets its subtractions in ascending k, the order of ldl_solve's gathered sums), so
// the columns again equal QDLDL's solves of them bit for bit.
__kernel void ldl_solve_cols(const int n,
                             const int c,                 // chunks of 8 right-hand sides
                             __global const int *Lp,      // (n + 1,) L by columns (CSC)
                             __global const int *Li,
                             __global const double *Lx,
                             __global const double *dinv, // (n,) 1 / d
                             __global const int *perm,    // (n,) row i of P A P^T: row perm[i] of A
                             __global const double8 *B,   // (n, c) right-hand sides
                             __global double8 *X,         // (n, c) work space
                             __global double8 *Y)         // (n, c) solution
{
    const int w = get_global_id(0);
    if (w >= c) return;
    for (int i = 0; i < n; ++i) X[c * i + w] = B[c * perm[i] + w];
    for (int j = 0; j < n; ++j) {
        const double8 y = X[c * j + w];
        for (int k = Lp[j]; k < Lp[j + 1]; ++k) X[c * Li[k] + w] -= Lx[k] * y;
    }
    for (int j = n - 1; j >= 0; --j) {
        double8 acc = X[c * j + w] * dinv[j];
        for (int k = Lp[j]; k < Lp[j + 1]; ++k) acc -= Lx[k] * X[c * Li[k] + w];
        X[c * j + w] = acc;
        Y[c * perm[j] + w] = acc;
    }
}
