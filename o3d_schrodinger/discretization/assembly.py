"""What every operator's assembly shares: checked arrays and their topology, the left-to-right
segment sums of the NumPy twins, and the OpenCL host buffers over NumPy arrays."""

from __future__ import annotations

import numpy as np

from o3d_schrodinger.discretization.topology import Topology, build_topology

__all__ = ["prepare_arrays", "segment_sums", "device_buffers", "topology_buffers", "TopologyBuffers",
           "output_buffer", "read_back"]


def segment_sums(values: np.ndarray, ptr: np.ndarray) -> np.ndarray:
    """``out[s] = values[ptr[s]] + values[ptr[s] + 1] + ...`` left to right, as the kernels' loops.

    Parameters
    ----------
    values : (p,) float64
    ptr : (s + 1,) int, non-decreasing segment bounds into ``values``

    Returns
    -------
    (s,) float64
        Each segment summed in order from 0.0 (empty segments give 0.0). NumPy's ``reduceat``
        sums long segments pairwise, which differs from a loop in the last bits; this one is
        bit for bit the kernels' order. Work ``O(p)`` plus one step per element of the
        longest segment.
    """
    ptr = np.asarray(ptr, dtype=np.int64)
    counts = np.diff(ptr)
    out = np.zeros(counts.size)
    if counts.size == 0 or values.size == 0:
        return out
    order = np.argsort(-counts, kind="stable")  # longest first: step c touches a prefix
    starts = ptr[:-1][order]
    sorted_counts = counts[order]
    acc = np.zeros(counts.size)
    longest = int(sorted_counts[0])
    # how many segments are longer than c, for every c
    alive = np.searchsorted(-sorted_counts, -np.arange(longest), side="left")
    for c in range(longest):
        a = int(alive[c])
        acc[:a] += values[starts[:a] + c]
    out[order] = acc
    return out


def prepare_arrays(vertices, triangles, topology):
    """Arrays ready for the kernels. Raw arrays are checked (shapes, dtypes, index range,
    finiteness: clear errors); a caller passing a ``Topology`` has built it from arrays that
    were checked already (as :func:`~o3d_schrodinger.describe` does), so the O(n) checks are not
    repeated on that hot path, only the sizes are compared.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    triangles : (m, 3) array_like of int
    topology : Topology or None

    Returns
    -------
    vertices : (n, 3) float64, C-contiguous
    triangles : (m, 3) int32, C-contiguous
    topology : Topology
    """
    if topology is None:
        from o3d_schrodinger.io.mesh import validate_arrays

        vertices, triangles = validate_arrays(vertices, triangles)
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    t = np.ascontiguousarray(triangles, dtype=np.int32)
    if topology is None:
        return v, t, build_topology(t, len(v))
    if v.ndim != 2 or v.shape != (topology.n, 3) or t.ndim != 2 or t.shape[1] != 3:
        raise ValueError(f"vertices {v.shape} and triangles {t.shape} do not match the topology "
                         f"of {topology.n} vertices")
    return v, t, topology


def device_buffers(ctx, *, in_place=False, **arrays):
    """Read-only device buffers of host arrays: copies, or with ``in_place`` buffers over the
    arrays themselves (no copy on CPU devices; the caller keeps the arrays alive and reads the
    results back before returning).

    Parameters
    ----------
    ctx : pyopencl.Context
    in_place : bool
    **arrays : ndarray
        The host arrays, by the names the buffers get.

    Returns
    -------
    dict of str to pyopencl.Buffer
    """
    import pyopencl as cl

    mf = cl.mem_flags
    flags = mf.READ_ONLY | (mf.USE_HOST_PTR if in_place else mf.COPY_HOST_PTR)
    return {k: cl.Buffer(ctx, flags, hostbuf=a) for k, a in arrays.items()}


#: The device buffers of a topology, by name: the table each is made of.
_TABLES = {"t": "triangles", "indptr": "indptr", "indices": "indices", "eptr": "entry_ptr",
           "etri": "entry_tris", "ecorner": "entry_corner", "vt_ptr": "vt_ptr",
           "vt_tri": "vt_tri", "diag_pos": "diag_pos", "pairs": "entry_pairs"}


class TopologyBuffers(dict):
    """Device copies of a topology's tables, each made the first time a kernel asks for it
    (``buffers["indptr"]``): a kernel that reads the pairs never makes the lists."""

    def __init__(self, ctx, topo: Topology, triangles=None):
        super().__init__()
        self.ctx, self.topo, self.triangles = ctx, topo, triangles
        self.host: dict[str, np.ndarray] = {}

    def __missing__(self, key):
        if key not in _TABLES:
            raise KeyError(key)
        host = getattr(self.topo, _TABLES[key])
        if key == "t" and host is None:
            host = self.triangles
        if host is None:
            raise KeyError(f"the topology has no {_TABLES[key]}")
        dtype = np.int64 if key == "diag_pos" else np.int32
        # read in place (no device copy on CPU devices); the array lives as long as its buffer
        array = self.host[key] = np.ascontiguousarray(host, dtype=dtype)
        buf = device_buffers(self.ctx, in_place=True, **{key: array})[key]
        self[key] = buf
        return buf


def topology_buffers(ctx, topo: Topology, triangles):
    """Device buffers over the (read-only) topology tables, made once per topology and context
    (each when first asked for, :class:`TopologyBuffers`). The buffers read the tables in place
    (``USE_HOST_PTR``: no copy on CPU devices, where a copy doubled the tables' memory, 0.6 GiB
    at 2.1M vertices); the tables live as long as the topology, which holds the buffers.

    Parameters
    ----------
    ctx : pyopencl.Context
    topo : Topology
    triangles : (m, 3) int32
        Used when the topology does not hold its triangles.

    Returns
    -------
    TopologyBuffers
        A dict of str to pyopencl.Buffer: ``t``, ``indptr``, ``indices``, ``eptr``, ``etri``,
        ``ecorner``, ``vt_ptr``, ``vt_tri``, ``diag_pos``, ``pairs``.
    """
    cache = topo.device.get(id(ctx))
    if cache is None or cache[0] is not ctx:
        topo.device.clear()  # one context at a time (opencl.reset() makes a new one)
        cache = topo.device[id(ctx)] = (ctx, TopologyBuffers(ctx, topo, triangles))
    elif not isinstance(cache[1], TopologyBuffers):   # buffers the builder left: kept
        bufs = TopologyBuffers(ctx, topo, triangles)
        bufs.update(cache[1])
        cache = topo.device[id(ctx)] = (ctx, bufs)
    return cache[1]


def output_buffer(ctx, n_items):
    """A host array and a device buffer over it (zero-copy on CPU devices).

    Parameters
    ----------
    ctx : pyopencl.Context
    n_items : int

    Returns
    -------
    host : (max(n_items, 1),) float64
    buffer : pyopencl.Buffer
    """
    import pyopencl as cl

    host = np.empty(max(n_items, 1), dtype=np.float64)
    buf = cl.Buffer(ctx, cl.mem_flags.WRITE_ONLY | cl.mem_flags.USE_HOST_PTR, hostbuf=host)
    return host, buf


def read_back(queue, host, buf, n_items):
    """The first ``n_items`` of ``host`` after the device's writes to ``buf`` are in it.

    Parameters
    ----------
    queue : pyopencl.CommandQueue
    host : ndarray
    buf : pyopencl.Buffer
    n_items : int

    Returns
    -------
    ndarray
    """
    import pyopencl as cl

    cl.enqueue_copy(queue, host, buf)  # synchronises USE_HOST_PTR memory with the host
    return host[:n_items]
