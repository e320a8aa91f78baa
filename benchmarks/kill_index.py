"""SIGKILL / SIGTERM against ``o3d-schrodinger index --workers 2``, over and over.

After every kill: the index passes ``PRAGMA integrity_check``, holds each shape at most once,
loses none it held before, every stored signature equals the one computed without any kill,
and no process of the killed run (a worker) is left after a short grace. At the end a run
without a kill completes the index. Prints the counts as JSON.

    python benchmarks/kill_index.py --kills 20 --shapes 16
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FAST = ["--k", "100", "--samples", "100", "--signature", "both", "--backend", "numpy"]


def write_shapes(folder: Path, n: int) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from fuzz_files import _sphere

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        v, f, c = _sphere(60 + i % 3, 110 + 2 * (i % 4))  # about 6.6k vertices: a second a shape
        v = v * np.array([1.0, 1.0 + 0.15 * i, 1.0 + 0.1 * (i % 3)])
        lines = [f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty double x\n"
                 "property double y\nproperty double z\nproperty uchar red\nproperty uchar green\n"
                 f"property uchar blue\nelement face {len(f)}\nproperty list uchar int vertex_indices\n"
                 "end_header"]
        lines += [" ".join(f"{x:.9g}" for x in p) + " " + " ".join(str(int(round(255 * x))) for x in q)
                  for p, q in zip(v, c)]
        lines += ["3 " + " ".join(map(str, t)) for t in f]
        (folder / f"shape{i:02d}.ply").write_text("\n".join(lines) + "\n")


def _env():
    return dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))


def _index(folder, db, *, workers=2):
    return [sys.executable, "-m", "o3d_schrodinger", "index", str(folder), "--db", str(db),
            "--workers", str(workers), *FAST]


def rows(db) -> dict:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        got = con.execute("SELECT file, signature FROM shapes").fetchall()
    finally:
        con.close()
    keys = [k for k, _ in got]
    if len(keys) != len(set(keys)):
        raise AssertionError(f"duplicated entries: {keys}")
    return {k: np.frombuffer(b, dtype="<f8") for k, b in got}


def children_of(pid: int) -> list:
    """Processes started by ``pid`` (our workers carry O3DS_PARENT_PID=pid)."""
    found = []
    tag = f"O3DS_PARENT_PID={pid}".encode()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            env = Path(f"/proc/{entry}/environ").read_bytes()
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        if tag in env.split(b"\0") and stat.split(") ", 1)[1][0] != "Z":
            found.append(int(entry))
    return found


def kill_loop(kills: int, shapes: int, *, seed: int = 0, folder=None) -> dict:
    rng = np.random.default_rng(seed)
    tmp = tempfile.TemporaryDirectory(prefix="o3ds-kill-") if folder is None else None
    where = Path(tmp.name if tmp else folder)
    data = where / "shapes"
    write_shapes(data, shapes)
    ref_db = where / "reference.sqlite"
    subprocess.run(_index(data, ref_db, workers=1), env=_env(), check=True, capture_output=True)
    ref = rows(ref_db)
    db = where / "killed.sqlite"
    held: dict = {}
    report = {"kills": 0, "sigkill": 0, "sigterm": 0, "lost": 0, "duplicated": 0, "wrong": 0,
              "orphans": 0, "completed_runs": 0, "entries_after_kills": [], "sigterm_exit_codes": []}
    i = 0
    while report["kills"] < kills and i < 3 * kills:
        i += 1
        if len(held) == shapes:  # full: start again so that every kill hits work in progress
            db.unlink()
            for extra in ("-wal", "-shm"):
                Path(str(db) + extra).unlink(missing_ok=True)
            held = {}
        proc = subprocess.Popen(_index(data, db), env=_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        time.sleep(float(rng.uniform(1.0, 3.0)))  # a run of 12 shapes takes about 5 s
        workers = children_of(proc.pid)
        sig = signal.SIGKILL if report["kills"] % 2 == 0 else signal.SIGTERM
        if proc.poll() is None:
            proc.send_signal(sig)
            report["kills"] += 1
            report["sigkill" if sig == signal.SIGKILL else "sigterm"] += 1
        else:
            report["completed_runs"] += 1
        sent = proc.returncode is None
        code = proc.wait()
        proc.stderr.read()
        proc.stderr.close()
        if sent and sig == signal.SIGTERM:
            report["sigterm_exit_codes"].append(code)
        deadline = time.time() + 5.0
        left = children_of(proc.pid)
        while left and time.time() < deadline:
            time.sleep(0.2)
            left = children_of(proc.pid)
        report["orphans"] += len(left)
        for pid in left:  # clean up so the next round is not disturbed
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        got = rows(db) if db.exists() else {}
        report["lost"] += len(set(held) - set(got))
        report["wrong"] += sum(not np.allclose(got[k], ref[k], rtol=0, atol=1e-12) for k in got)
        report["entries_after_kills"].append(len(got))
        report.setdefault("workers_seen", []).append(len(workers))
        held = got
    done = subprocess.run(_index(data, db), env=_env(), capture_output=True, text=True)
    final = rows(db)
    report["final_exit_code"] = done.returncode
    report["final_entries"] = len(final)
    report["final_matches_reference"] = final.keys() == ref.keys() and all(
        np.allclose(final[k], ref[k], rtol=0, atol=1e-12) for k in ref)
    if tmp:
        tmp.cleanup()
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--shapes", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rep = kill_loop(args.kills, args.shapes, seed=args.seed)
    print(json.dumps(rep, indent=1))
    ok = (rep["lost"] == rep["duplicated"] == rep["wrong"] == rep["orphans"] == 0
          and rep["final_matches_reference"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
