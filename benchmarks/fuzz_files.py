"""Fuzz the mesh readers through the command line: random byte mutations of PLY, OFF, OBJ, GLB
and STL seeds, each file run through ``o3d-schrodinger describe`` in its own process.

A *crash* is a process killed by a signal (negative return code, or 139 from a shell); a
*traceback* is a Python traceback on stderr. Everything else must be exit 0, or exit 1 with one
``error: ...`` line. Prints the counts per format and in total as JSON.

    python benchmarks/fuzz_files.py --files 300 --jobs 2 --seed 0

``--clouds N`` adds ``N`` coloured point clouds (``.xyzrgb``, 602 points of a sphere) with one to
three coordinates each blown up to ``±10^u``, ``u`` uniform in [1, 245]: a scanner's stray points,
counted apart (``"clouds"``):

    python benchmarks/fuzz_files.py --files 0 --clouds 35 --jobs 2 --seed 0
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import struct
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FORMATS = ("ply", "ply-ascii", "off", "obj", "glb", "stl")


def _sphere(n_lat=8, n_lon=12):
    v = [[0.0, 0.0, 1.0]]
    for i in range(1, n_lat):
        th = np.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * np.pi * j / n_lon
            v.append([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    v.append([0.0, 0.0, -1.0])
    v = np.array(v)
    f = []
    for j in range(n_lon):
        f.append([0, 1 + j, 1 + (j + 1) % n_lon])
    for i in range(n_lat - 2):
        a, b = 1 + i * n_lon, 1 + (i + 1) * n_lon
        for j in range(n_lon):
            j2 = (j + 1) % n_lon
            f += [[a + j, b + j, b + j2], [a + j, b + j2, a + j2]]
    last = len(v) - 1
    base = 1 + (n_lat - 2) * n_lon
    for j in range(n_lon):
        f.append([base + j, last, base + (j + 1) % n_lon])
    c = 0.5 + 0.4 * np.sign(np.sin(3 * np.pi * v[:, 2:3])) * np.ones((1, 3))
    return v, np.array(f), c


def seeds() -> dict:
    """One valid small file of each format, made in code (``{format: bytes}``)."""
    v, f, c = _sphere()
    c8 = np.round(c * 255).astype(np.uint8)
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\n"
            "property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
            f"property uchar blue\nelement face {len(f)}\nproperty list uchar int vertex_indices\n"
            "end_header\n").encode()
    vrec = np.zeros(len(v), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
    vrec["p"], vrec["c"] = v, c8
    frec = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    frec["n"], frec["i"] = 3, f
    ply = head + vrec.tobytes() + frec.tobytes()
    # ASCII PLY with float colours and the two polar fans merged into polygons
    lines = [f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty double x\nproperty double y\n"
             "property double z\nproperty float red\nproperty float green\nproperty float blue\n"
             f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header"]
    lines += [" ".join(f"{x:.6g}" for x in (*p, *q)) for p, q in zip(v, c)]
    lines += ["4 " + " ".join(map(str, t)) + f" {t[0]}" if i % 7 == 0 else "3 " + " ".join(map(str, t))
              for i, t in enumerate(f)]
    ply_ascii = ("\n".join(lines) + "\n").encode()
    off = ["COFF", f"{len(v)} {len(f)} 0"]
    off += [" ".join(f"{x:.6g}" for x in p) + " " + " ".join(str(int(x)) for x in q) + " 255"
            for p, q in zip(v, c8)]
    off += ["3 " + " ".join(map(str, t)) for t in f]
    obj = [f"v {p[0]:.6g} {p[1]:.6g} {p[2]:.6g} {q[0]:.4g} {q[1]:.4g} {q[2]:.4g}" for p, q in zip(v, c)]
    obj += ["f " + " ".join(str(i + 1) for i in t) for t in f]
    tri = np.zeros(len(f), dtype=[("n", "<f4", 3), ("p", "<f4", (3, 3)), ("a", "<u2")])
    tri["p"] = v[f]
    stl = b"\0" * 80 + struct.pack("<I", len(f)) + tri.tobytes()
    return {"ply": ply, "ply-ascii": ply_ascii, "off": ("\n".join(off) + "\n").encode(),
            "obj": ("\n".join(obj) + "\n").encode(), "glb": _glb(v, f, c), "stl": stl}


def _glb(v, f, c) -> bytes:
    pos = v.astype("<f4").tobytes()
    col = c.astype("<f4").tobytes()
    idx = f.astype("<u2").tobytes()
    binary = pos + col + idx
    binary += b"\0" * (-len(binary) % 4)
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "scene": 0,
           "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1}, "indices": 2}]}],
           "buffers": [{"byteLength": len(binary)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                           {"buffer": 0, "byteOffset": len(pos), "byteLength": len(col)},
                           {"buffer": 0, "byteOffset": len(pos) + len(col), "byteLength": len(idx)}],
           "accessors": [
               {"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
                "min": v.min(0).tolist(), "max": v.max(0).tolist()},
               {"bufferView": 1, "componentType": 5126, "count": len(v), "type": "VEC3"},
               {"bufferView": 2, "componentType": 5123, "count": f.size, "type": "SCALAR"}]}
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def mutate(data: bytes, rng) -> bytes:
    """One to four random edits: byte flips, random bytes, digit changes, cuts, insertions."""
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 5))):
        if not b:
            break
        op = rng.integers(0, 6)
        i = int(rng.integers(0, len(b)))
        if op == 0:
            b[i] ^= 1 << int(rng.integers(0, 8))
        elif op == 1:
            b[i] = int(rng.integers(0, 256))
        elif op == 2:                       # a digit in the text: counts and indices
            digits = [k for k in range(max(0, i - 200), min(len(b), i + 200)) if 48 <= b[k] <= 57]
            if digits:
                b[digits[int(rng.integers(0, len(digits)))]] = int(rng.integers(48, 58))
        elif op == 3:
            del b[i:i + int(rng.integers(1, 64))]
        elif op == 4:
            b[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 16)), dtype=np.uint8))
        else:
            b[i:i + 4] = struct.pack("<i", int(rng.choice([-1, 2 ** 31 - 1, 10 ** 6, -(2 ** 31)])))
    return bytes(b)


def run_one(path: Path, timeout: float = 120) -> dict:
    out = path.with_suffix(".npz")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    try:
        r = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "describe", str(path), "-o", str(out),
                            "--k", "8", "--samples", "8", "--bins", "16", "--backend", "numpy",
                            *(["--potential", "none"] if path.suffix == ".stl" else [])],
                           capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"file": path.name, "outcome": "timeout", "stderr": ""}
    err = r.stderr
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning: ")]
    if r.returncode < 0 or r.returncode >= 128:
        outcome = "crash"
    elif "Traceback" in err:
        outcome = "traceback"
    elif r.returncode == 0:
        outcome = "ok"
    elif r.returncode == 1 and len(lines) == 1 and lines[0].startswith("error: "):
        outcome = "error"
    else:
        outcome = "odd"
    return {"file": path.name, "outcome": outcome, "rc": r.returncode, "stderr": err[-400:]}


def stray_clouds(n: int, rng, where: Path) -> list:
    """``n`` cloud files, each a sphere's 602 points with 1-3 coordinates blown up."""
    v = _sphere(16, 40)[0]
    c = 0.5 + 0.4 * np.sign(np.sin(3 * np.pi * v[:, 2:3])) * np.ones((1, 3))
    paths = []
    for i in range(n):
        p = v.copy()
        for _ in range(int(rng.integers(1, 4))):
            p[int(rng.integers(len(p))), int(rng.integers(3))] = \
                float(rng.choice([-1, 1])) * 10.0 ** rng.uniform(1, 245)
        path = where / f"c{i:04d}-cloud.xyzrgb"
        np.savetxt(path, np.hstack([p, c]), fmt="%.17g")
        paths.append(path)
    return paths


def fuzz(n_files: int, *, seed: int = 0, jobs: int = 2, folder=None, clouds: int = 0) -> dict:
    """Mutate ``n_files`` files (round-robin over the formats) and run each, with ``clouds``
    clouds of stray points (:func:`stray_clouds`); returns counts and the details of every
    crash, traceback, timeout or odd exit."""
    rng = np.random.default_rng(seed)
    base = seeds()
    tmp = tempfile.TemporaryDirectory(prefix="o3ds-fuzz-") if folder is None else None
    where = Path(tmp.name if tmp else folder)
    paths = []
    for i in range(n_files):
        fmt = FORMATS[i % len(FORMATS)]
        suffix = "ply" if fmt.startswith("ply") else fmt
        p = where / f"m{i:04d}-{fmt}.{suffix}"
        p.write_bytes(mutate(base[fmt], rng))
        paths.append(p)
    cloud_paths = stray_clouds(clouds, rng, where)
    with cf.ThreadPoolExecutor(jobs) as pool:
        results = list(pool.map(run_one, paths))
        cloud_results = list(pool.map(run_one, cloud_paths))
    if tmp:
        tmp.cleanup()
    total = Counter(r["outcome"] for r in results)
    by_format = {fmt: dict(Counter(r["outcome"] for r in results
                                   if r["file"].split("-", 1)[1].rsplit(".", 1)[0] == fmt))
                 for fmt in FORMATS}
    errors = Counter(r["stderr"].strip().splitlines()[-1].split(": ", 2)[-1][:60]
                     for r in results if r["outcome"] == "error")
    bad = [r for r in results + cloud_results
           if r["outcome"] in ("crash", "traceback", "timeout", "odd")]
    return {"files": n_files, "seed": seed, "total": dict(total), "by_format": by_format,
            "clouds": dict(Counter(r["outcome"] for r in cloud_results)),
            "common_errors": dict(errors.most_common(12)), "bad": bad}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--clouds", type=int, default=0, help="clouds with stray points, apart")
    args = ap.parse_args(argv)
    res = fuzz(args.files, seed=args.seed, jobs=args.jobs, clouds=args.clouds)
    print(json.dumps(res, indent=1))
    return 0 if not res["bad"] else 1


if __name__ == "__main__":
    sys.exit(main())
