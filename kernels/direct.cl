// The cotangent operator S = K + M diag(V) and the lumped mass straight from the triangles, in
// CSR, without the topology tables (o3s.laplacian's operator over the vertices given;
// discretization/cotangent.py's cotangent_direct). Three passes, no gather at random:
//
//   direct_corners: one work-item per triangle computes its half-cotangents and area with
//     cotangent.cl's triangle_cotangents formulas (the same IEEE operations, one lane) and
//     writes each corner k = 3 t + c into its vertex's segment (vt_ptr from the host's
//     counts, a slot taken with atomic_inc): the other two vertices and, beside them, the
//     half-cotangent facing the edge to each; and the triangle's area. The one random pass.
//   direct_lengths: one work-item per vertex counts its row's distinct columns from its
//     segment (read in order), and raises `flags` bit 1 for a triangle with a repeated index.
//   direct_rows: one work-item per vertex sorts, in private memory, one key (column, opposite
//     corner + 1) per incident triangle and other vertex (and (i, 0) for the diagonal), with
//     the weight facing that edge, and its corners with their areas, and sums what
//     cotangent.cl's cotangent_rows sums in the order it does (each entry's weights by corner
//     from 0.0, the diagonal the entries' sums by column, the mass the areas by triangle, over
//     3): the same bits as the tables' assembly and its NumPy twin. It writes the columns and
//     values, the mass, the rows with an edge of one triangle, and adds to flags[1] one for
//     each triangle of an entry whose opposite vertex an earlier one has (6 per repeated
//     triangle).
// Deterministic apart from the atomics' slots, which the sorts undo.
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF
#ifdef __clang__
#define SQRT(x) __builtin_sqrt(x)
#else
#define SQRT(x) sqrt(x)
#endif

// Most triangles at a vertex (topology.py's MAX_CORNERS): a row has 2 MAX_CORNERS + 1 keys.
#define MAX_CORNERS 64
#define MAX_LIST (2 * MAX_CORNERS + 1)

__kernel void direct_corners(__global const double *vertices,   // (n, 3)
                             __global const int *triangles,     // (m, 3)
                             const int m, const double eps,     // degeneracy threshold
                             __global const int *vt_ptr,        // (n + 1,)
                             __global volatile int *cursor,     // (n,) zeros
                             __global int4 *items,              // (3 m,) (k, next, previous, 0)
                             __global double2 *weights,         // (3 m,) (h next, h previous)
                             __global double *areas)            // (m,)
{
    const int t = get_global_id(0);
    if (t >= m) return;
    const int a = triangles[3 * t], b = triangles[3 * t + 1], c = triangles[3 * t + 2];
    const double ax = vertices[3 * a], ay = vertices[3 * a + 1], az = vertices[3 * a + 2];
    const double bx = vertices[3 * b], by = vertices[3 * b + 1], bz = vertices[3 * b + 2];
    const double cx = vertices[3 * c], cy = vertices[3 * c + 1], cz = vertices[3 * c + 2];
    const double abx = bx - ax, aby = by - ay, abz = bz - az;
    const double acx = cx - ax, acy = cy - ay, acz = cz - az;
    const double bcx = cx - bx, bcy = cy - by, bcz = cz - bz;
    const double nx = aby * acz - abz * acy;
    const double ny = abz * acx - abx * acz;
    const double nz = abx * acy - aby * acx;
    const double twice_area = SQRT(nx * nx + ny * ny + nz * nz);
    const double lab = abx * abx + aby * aby + abz * abz;
    const double lac = acx * acx + acy * acy + acz * acz;
    const double lbc = bcx * bcx + bcy * bcy + bcz * bcz;
    const double dot_a = abx * acx + aby * acy + abz * acz;
    const double longer = lac > lbc ? lac : lbc;
    const double longest = lab > longer ? lab : longer;
    const int kept = twice_area > eps * longest;
    const double inv = 1.0 / (2.0 * (kept ? twice_area : 1.0));
    const double h0 = kept ? dot_a * inv : 0.0;
    const double h1 = kept ? -(abx * bcx + aby * bcy + abz * bcz) * inv : 0.0;
    const double h2 = kept ? (acx * bcx + acy * bcy + acz * bcz) * inv : 0.0;
    const double area = kept ? 0.5 * twice_area : 0.0;
    // at corner c the edge to the vertex at c + 1 faces the corner c + 2, and the other way
    areas[t] = area;
    const int sa = vt_ptr[a] + atomic_inc(&cursor[a]);
    items[sa] = (int4)(3 * t, b, c, 0);
    weights[sa] = (double2)(h2, h1);
    const int sb = vt_ptr[b] + atomic_inc(&cursor[b]);
    items[sb] = (int4)(3 * t + 1, c, a, 0);
    weights[sb] = (double2)(h0, h2);
    const int sc = vt_ptr[c] + atomic_inc(&cursor[c]);
    items[sc] = (int4)(3 * t + 2, a, b, 0);
    weights[sc] = (double2)(h1, h0);
}

__kernel void direct_lengths(__global const int *vt_ptr, const int n,
                             __global const int4 *items,
                             __global int *row_len,          // (n,) distinct columns
                             __global volatile int *flags)   // [0] bit 1: a repeated index
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int p0 = vt_ptr[i], p1 = vt_ptr[i + 1];
    int cols[2 * MAX_CORNERS];
    int len = 0, bad = 0, distinct = 1;
    for (int p = p0; p < p1; ++p) {
        const int4 it = items[p];
        bad |= (it.y == i) | (it.z == i);
        cols[len++] = it.y;
        cols[len++] = it.z;
    }
    for (int a = 0; a < len; ++a) {
        int seen = 0;
        for (int b = 0; b < a && !seen; ++b) seen = cols[b] == cols[a];
        distinct += !seen;
    }
    row_len[i] = distinct;
    if (bad) atomic_or(&flags[0], 1);
}

__kernel void direct_rows(__global const int *vt_ptr, __global const int4 *items,
                          __global const double2 *weights, __global const double *areas,
                          __global const int *indptr,
                          const int n,
                          __global const double *potential,   // (n,) V
                          __global int *indices,              // (nnz,)
                          __global double *data,              // (nnz,)
                          __global double *mass,              // (n,)
                          __global char *boundary,            // (n,)
                          __global volatile int *flags)       // [1]: 6 per repeated triangle
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int p0 = vt_ptr[i], p1 = vt_ptr[i + 1];
    long keys[MAX_LIST];        // (column, opposite corner + 1)
    double w[MAX_LIST];         // the half-cotangent facing that edge
    int opposite[MAX_LIST];     // the vertex at that corner
    int tri[MAX_CORNERS];       // the incident triangles
    int len = 0;
    keys[len] = (long)i << 32;
    w[len] = 0.0;
    opposite[len++] = -1;
    for (int p = p0; p < p1; ++p) {
        const int4 it = items[p];
        const double2 h = weights[p];
        const int c = it.x % 3, t3 = it.x - c;
        keys[len] = ((long)it.y << 32) | (long)(t3 + (c + 2) % 3 + 1);
        w[len] = h.x;
        opposite[len++] = it.z;
        keys[len] = ((long)it.z << 32) | (long)(t3 + (c + 1) % 3 + 1);
        w[len] = h.y;
        opposite[len++] = it.y;
        tri[p - p0] = t3 / 3;
    }
    for (int a = 1; a < len; ++a) {   // insertion sorts: a handful of keys
        const long key = keys[a];
        const double wa = w[a];
        const int o = opposite[a];
        int q = a - 1;
        while (q >= 0 && keys[q] > key) {
            keys[q + 1] = keys[q];
            w[q + 1] = w[q];
            opposite[q + 1] = opposite[q];
            --q;
        }
        keys[q + 1] = key;
        w[q + 1] = wa;
        opposite[q + 1] = o;
    }
    const int d = p1 - p0;
    for (int a = 1; a < d; ++a) {
        const int key = tri[a];
        int q = a - 1;
        while (q >= 0 && tri[q] > key) {
            tri[q + 1] = tri[q];
            --q;
        }
        tri[q + 1] = key;
    }
    double area = 0.0;
    for (int a = 0; a < d; ++a) area += areas[tri[a]];
    const double mi = area / 3.0;
    int pos = indptr[i] - 1, start = 0, same = 0, single = 0, diag_at = 0;
    double sum = 0.0, diag = 0.0;
    for (int a = 0; a < len; ++a) {
        const int col = (int)(keys[a] >> 32);
        if (a == 0 || col != (int)(keys[a - 1] >> 32)) {   // a new entry
            ++pos;
            start = a;
            indices[pos] = col;
            sum = 0.0;
            if (col == i) diag_at = pos;
        } else {
            int again = 0;
            for (int b = start; b < a; ++b) again |= opposite[b] == opposite[a];
            same += again;
        }
        if (col != i) sum += w[a];
        const int ends = a + 1 == len || (int)(keys[a + 1] >> 32) != col;
        if (ends && col != i) {
            data[pos] = -sum;
            diag += sum;
            single |= a == start;
        }
    }
    mass[i] = mi;
    data[diag_at] = diag + mi * potential[i];
    boundary[i] = single;
    if (same) atomic_add(&flags[1], same);
}
