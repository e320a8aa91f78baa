// The operator's sparsity pattern and incidence tables (discretization/topology.py's Topology),
// built on the device: the same tables, bit for bit, as the NumPy twin build_topology, which
// sorts packed keys. Three passes, the per-vertex ones in private memory:
//
//   vertex_corners: one work-item per triangle writes each corner k = 3 t + c, with the other
//     two vertices of the triangle, into its vertex's segment (vt_ptr from the host's counts)
//     at a slot taken with atomic_inc (so the per-vertex passes read their rows in order and
//     gather nothing at random): the order within a segment is the device's, which
//   row_lengths: one work-item per vertex undoes (it sorts its corners: the twin's order,
//     ascending triangle, for the triangle table) and counts the row's distinct
//     columns, from one key (column, opposite corner + 1) per incident triangle and other
//     vertex, and (i, 0) for the diagonal, sorted. A triangle with a repeated index raises
//     `flags` bit 1 (the host then takes the twin: such a pair is not an edge), an edge of
//     more than two triangles bit 2 (its entries then need their lists).
//   row_entries: one work-item per vertex sorts the same keys again: in that order they are
//     the row's entry lists, as the twin orders them (by column, then by corner, so by
//     triangle). It writes the row (columns ascending, the diagonal's position), the first two
//     corners of each entry (the pad corner 3 m where there are fewer), where an edge has more
//     than two triangles (`lists`) the lists themselves (opposite corners, -1 for the
//     diagonal, and where each starts; otherwise topology.py derives them from the pairs when
//     they are read), the rows with an edge of one triangle (`boundary`), and adds to
//     `flags[1]` one for each triangle of a list whose opposite vertex an earlier one of the
//     list has: a triangle on the vertex set of an earlier one, counted on each of its 3 edges
//     from both ends (6 times).
// Row i's lists start at 2 vt_ptr[i] + i: each incident triangle lists twice (once per other
// vertex), the diagonal once. Deterministic apart from the atomics, which the sort undoes.

// Most triangles at a vertex (topology.py's MAX_CORNERS): a row has 2 MAX_CORNERS + 1 keys.
#define MAX_CORNERS 64
#define MAX_LIST (2 * MAX_CORNERS + 1)

__kernel void vertex_corners(__global const int *triangles,   // (m, 3)
                             const int m,
                             __global const int *vt_ptr,      // (n + 1,) segment starts
                             __global volatile int *cursor,   // (n,) zeros
                             __global int4 *items)            // (3 m,) (corner, next, previous, 0)
{   // one work-item per triangle: each corner goes to its vertex's segment with the other two
    // vertices, so the per-vertex passes read their rows in order, gathering nothing
    const int t = get_global_id(0);
    if (t >= m) return;
    const int a = triangles[3 * t], b = triangles[3 * t + 1], c = triangles[3 * t + 2];
    items[vt_ptr[a] + atomic_inc(&cursor[a])] = (int4)(3 * t, b, c, 0);
    items[vt_ptr[b] + atomic_inc(&cursor[b])] = (int4)(3 * t + 1, c, a, 0);
    items[vt_ptr[c] + atomic_inc(&cursor[c])] = (int4)(3 * t + 2, a, b, 0);
}

// The row's keys (column, opposite corner + 1), with the vertex at that corner beside each,
// sorted, from the vertex's items[p0..p1); returns how many.
inline int row_keys(const int i, const int p0, const int p1, __global const int4 *items,
                    long *keys, int *opposite)
{
    int len = 0;
    keys[len] = (long)i << 32;
    opposite[len++] = -1;
    for (int p = p0; p < p1; ++p) {
        const int4 it = items[p];          // corner k = 3 t + c, the vertices at c + 1, c + 2
        const int c = it.x % 3, t3 = it.x - c;
        // the edge to the vertex at c + 1 faces the corner c + 2, and the other way round
        keys[len] = ((long)it.y << 32) | (long)(t3 + (c + 2) % 3 + 1);
        opposite[len++] = it.z;
        keys[len] = ((long)it.z << 32) | (long)(t3 + (c + 1) % 3 + 1);
        opposite[len++] = it.y;
    }
    for (int a = 1; a < len; ++a) {
        const long key = keys[a];
        const int o = opposite[a];
        int q = a - 1;
        while (q >= 0 && keys[q] > key) {
            keys[q + 1] = keys[q];
            opposite[q + 1] = opposite[q];
            --q;
        }
        keys[q + 1] = key;
        opposite[q + 1] = o;
    }
    return len;
}

__kernel void row_lengths(__global const int *vt_ptr, const int n,
                          __global const int4 *items,
                          __global int *vt_tri,          // (3 m,) the triangles, ascending
                          __global int *row_len,         // (n,) distinct columns
                          __global volatile int *flags)  // [0]: bits
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int p0 = vt_ptr[i], p1 = vt_ptr[i + 1];
    int corner[MAX_CORNERS];
    int bad = 0;
    for (int p = p0; p < p1; ++p) {   // the corners ascending: the order the atomics lost
        const int4 it = items[p];
        bad |= (it.y == i) | (it.z == i);
        int q = p - p0 - 1;
        while (q >= 0 && corner[q] > it.x) {
            corner[q + 1] = corner[q];
            --q;
        }
        corner[q + 1] = it.x;
    }
    for (int p = p0; p < p1; ++p) vt_tri[p] = corner[p - p0] / 3;
    if (bad) {   // a repeated index: no pattern here, the host takes the twin
        atomic_or(&flags[0], 1);
        row_len[i] = 1;
        return;
    }
    long keys[MAX_LIST];
    int opposite[MAX_LIST];
    const int len = row_keys(i, p0, p1, items, keys, opposite);
    int distinct = 1, run = 1, many = 0;
    for (int a = 1; a < len; ++a) {
        const int fresh = (keys[a] >> 32) != (keys[a - 1] >> 32);
        distinct += fresh;
        run = fresh ? 1 : run + 1;
        many |= run > 2;
    }
    row_len[i] = distinct;
    if (many) atomic_or(&flags[0], 2);
}

__kernel void row_entries(__global const int *vt_ptr, __global const int4 *items,
                          __global const int *indptr,
                          const int n, const int pad,           // 3 m: the corner whose value is 0
                          const int lists,                      // 1: write the entry lists
                          __global int *indices,                // (nnz,) columns, ascending per row
                          __global int *entry_ptr,              // (nnz + 1,) into the lists
                          __global int *entry_corner,           // (6 m + n,) opposite corners; -1
                          __global int2 *entry_pairs,           // (nnz,) the first two corners
                          __global long *diag_pos,              // (n,)
                          __global char *boundary,              // (n,) 1: an edge of one triangle
                          __global volatile int *flags)         // [1]: 6 per repeated triangle
{
    const int i = get_global_id(0);
    if (i >= n) return;
    const int p0 = vt_ptr[i], p1 = vt_ptr[i + 1];
    long keys[MAX_LIST];
    int opposite[MAX_LIST];
    const int len = row_keys(i, p0, p1, items, keys, opposite);
    const int e0 = 2 * p0 + i;
    int pos = indptr[i] - 1, start = 0, same = 0, single = 0;
    for (int a = 0; a < len; ++a) {
        const int col = (int)(keys[a] >> 32);
        const int corner = (int)(keys[a] & 0xffffffffL) - 1;
        if (lists) entry_corner[e0 + a] = corner;
        if (a == 0 || col != (int)(keys[a - 1] >> 32)) {   // a new entry
            ++pos;
            start = a;
            indices[pos] = col;
            if (lists) entry_ptr[pos] = e0 + a;
            entry_pairs[pos] = (int2)(corner < 0 ? pad : corner, pad);
            if (col == i) diag_pos[i] = pos;
        } else {
            if (a - start == 1) entry_pairs[pos].y = corner;
            int again = 0;
            for (int b = start; b < a; ++b) again |= opposite[b] == opposite[a];
            same += again;
        }
        // an off-diagonal entry whose run ends here with one triangle: a boundary edge
        const int ends = a + 1 == len || (int)(keys[a + 1] >> 32) != col;
        single |= ends && a == start && col != i;
    }
    boundary[i] = single;
    if (lists && i == n - 1) entry_ptr[pos + 1] = e0 + len;   // the end of the last list
    if (same) atomic_add(&flags[1], same);
}

