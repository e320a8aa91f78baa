"""Time and peak memory of ``describe`` on an OBJ whose texture image is very large, against
Open3D's OBJ reader alone on the same files, each in a fresh process.

The PNG (one colour, RGB, 8 bits) is streamed to a temporary folder row by row, so writing it
needs no image in memory. Prints one JSON line per size:

    python benchmarks/bench_big_texture.py --sizes 12000 16384
"""

from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_DESCRIBE = r"""
import json, resource, sys, time, warnings
sys.path.insert(0, sys.argv[2])
from o3d_schrodinger import describe
from o3d_schrodinger.errors import MeshFileError, RepairWarning
warnings.simplefilter("error")                   # Pillow's warnings among them
warnings.simplefilter("ignore", RepairWarning)   # the sphere's poles
start = time.perf_counter()
try:
    d = describe(sys.argv[1], k=10, samples=10, bins=30, backend="numpy")
    got = {"colour": d.mesh.colors[0].tolist()}
except MeshFileError as exc:
    got = {"refused": str(exc).split(") ", 1)[-1]}
print(json.dumps({"seconds": time.perf_counter() - start,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, **got}))
"""

_OPEN3D = r"""
import json, resource, sys, time
import open3d as o3d
start = time.perf_counter()
m = o3d.io.read_triangle_mesh(sys.argv[1])
print(json.dumps({"seconds": time.perf_counter() - start,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png(path: Path, size: int, rgb=(128, 64, 32)) -> None:
    row = b"\x00" + bytes(rgb) * size
    squeeze = zlib.compressobj(1)
    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n")
        fh.write(_chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0)))
        data = b"".join(squeeze.compress(row) for _ in range(size)) + squeeze.flush()
        fh.write(_chunk(b"IDAT", data) + _chunk(b"IEND", b""))


def write_obj(folder: Path, rings: int = 12, segments: int = 24) -> Path:
    """A lat-long sphere with texture coordinates, its MTL naming tex.png."""
    import math

    lines = ["mtllib s.mtl"]
    for i in range(rings + 1):
        th = math.pi * i / rings
        for j in range(segments + 1):
            ph = 2 * math.pi * j / segments
            lines.append(f"v {math.sin(th) * math.cos(ph):.9f} {math.sin(th) * math.sin(ph):.9f} "
                         f"{math.cos(th):.9f}")
            lines.append(f"vt {j / segments:.9f} {1 - i / rings:.9f}")
    lines.append("usemtl m")
    for i in range(rings):
        for j in range(segments):
            a, b = i * (segments + 1) + j + 1, (i + 1) * (segments + 1) + j + 1
            for tri in ((a, b, b + 1), (a, b + 1, a + 1)):
                lines.append("f " + " ".join(f"{v}/{v}" for v in tri))
    (folder / "s.obj").write_text("\n".join(lines) + "\n")
    (folder / "s.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd tex.png\n")
    return folder / "s.obj"


def _run(code: str, *args) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                         text=True, timeout=1800)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[12000, 16384])
    args = parser.parse_args(argv)
    for size in args.sizes:
        with tempfile.TemporaryDirectory(prefix="o3ds-bigtex-") as tmp:
            folder = Path(tmp)
            obj = write_obj(folder)
            write_png(folder / "tex.png", size)
            row = {"size": size, "pixels": size * size,
                   "png_bytes": (folder / "tex.png").stat().st_size,
                   "describe": _run(_DESCRIBE, obj, ROOT), "open3d_read": _run(_OPEN3D, obj)}
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
