"""Benchmark (not a test): one query against 1,000,000 signatures, and all pairs of 1,000.

Both use the exact closed-form 1-D EMD of :mod:`o3d_schrodinger.signature.emd`. Targets: a query in
under 1 s and the 1,000 x 1,000 matrix in under 1 s. Also times loading signatures from an
SQLite index (:mod:`o3d_schrodinger.retrieval.storing.index`) and a ranked :func:`~o3d_schrodinger.retrieval.storing.index.query`.

Run::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/query_bench.py [--n 1000000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from o3d_schrodinger.signature.emd import emd_to_many, pairwise_emd


def random_signatures(n, bins, rng):
    """``n`` random normalised histograms, ``(n, bins)`` float64."""
    H = rng.random((n, bins))
    H /= H.sum(axis=1, keepdims=True)
    return H


def best_of(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def bench_query(n, bins, rng, repeat):
    H = random_signatures(n, bins, rng)
    q = random_signatures(1, bins, rng)[0]
    sec, d = best_of(lambda: emd_to_many(q, H), repeat)
    ref = np.abs(np.cumsum(H[:1000], axis=1) - np.cumsum(q)).sum(axis=1)  # plain formula check
    err = float(np.max(np.abs(d[:1000] - ref)))
    print(f"query: emd_to_many against {n:,} x {bins} signatures: {sec:.3f} s "
          f"(best of {repeat}; max |diff| vs plain formula on 1000 rows {err:.1e})")
    start = time.perf_counter()
    top = np.argpartition(d, 10)[:10]
    top = top[np.argsort(d[top], kind="stable")]
    print(f"       top-10 selection: {time.perf_counter() - start:.3f} s")
    return sec


def bench_pairs(n, bins, rng, repeat):
    H = random_signatures(n, bins, rng)
    sec, D = best_of(lambda: pairwise_emd(H), repeat)
    C = np.cumsum(H, axis=1)
    rows = rng.choice(n, 20, replace=False)
    ref = np.abs(C[rows, None, :] - C[None, :, :]).sum(axis=2)
    err = float(np.max(np.abs(D[rows] - ref)))
    print(f"all pairs: pairwise_emd of {n:,} x {bins} signatures: {sec:.3f} s "
          f"(best of {repeat}; max |diff| vs plain formula on 20 rows {err:.1e})")
    return sec


def bench_sqlite(n, bins, rng):
    from o3d_schrodinger.retrieval.storing.index import SignatureIndex

    H = random_signatures(n, bins, rng)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "bench.sqlite"
        with SignatureIndex(db, {"bins": bins}) as idx:
            start = time.perf_counter()
            idx._con.execute("BEGIN")  # one transaction for the bulk load (the CLI commits per shape)
            idx._con.executemany(
                "INSERT INTO shapes(file, digest, class, bins, signature, params_json, timings_json,"
                " added) VALUES (?, ?, NULL, ?, ?, '{}', '{}', 0)",
                ((f"s{i:07d}", "-", bins, H[i].tobytes()) for i in range(n)))
            idx._con.execute("COMMIT")
            fill = time.perf_counter() - start
            load, _ = best_of(idx.load, 1)
            ranked, res = best_of(lambda: idx.query(H[0], 10, allow_mismatch=True), 1)
        print(f"sqlite: {n:,} shapes: bulk insert {fill:.2f} s, load_signatures {load:.3f} s, "
              f"query(k=10) incl. load {ranked:.3f} s; nearest {res[0]['file']} at {res[0]['distance']:.1e}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="signatures in the query benchmark")
    ap.add_argument("--pairs", type=int, default=1000, help="signatures in the all-pairs benchmark")
    ap.add_argument("--bins", type=int, default=120)
    ap.add_argument("--sqlite", type=int, default=100_000, help="shapes in the SQLite benchmark (0: skip)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    q = bench_query(args.n, args.bins, rng, args.repeat)
    p = bench_pairs(args.pairs, args.bins, rng, args.repeat)
    if args.sqlite:
        bench_sqlite(args.sqlite, args.bins, rng)
    print(f"targets (< 1 s): query {'met' if q < 1 else 'MISSED'}, all pairs {'met' if p < 1 else 'MISSED'}")


if __name__ == "__main__":
    main()
