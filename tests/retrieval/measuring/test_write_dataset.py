"""Writing the embedded data set: complete files under their final names or a clear error naming
the file, never empty or partial PLYs (a full disk)."""

from __future__ import annotations

import os

import open3d as o3d
import pytest

from o3d_schrodinger.files import OutputFileError
from o3d_schrodinger.io.plyoff import read_ply
from o3d_schrodinger.retrieval.measuring.datasets import write_dataset


def _full_disk_after(monkeypatch, good: int):
    """Open3D's writer as on a full disk after ``good`` files: it prints RPly's complaints on
    the C-level stderr, leaves the file cut short and still reports success."""
    real = o3d.io.write_triangle_mesh
    calls = []

    def write(path, mesh, **kw):
        calls.append(path)
        ok = real(path, mesh, **kw)
        if len(calls) > good:
            with open(path, "r+b") as fh:
                fh.truncate(os.path.getsize(path) // 3)
            os.write(2, b"RPly: Failed writing x of vertex 303 (binary output: double)\n" * 20)
        return ok

    monkeypatch.setattr(o3d.io, "write_triangle_mesh", write)
    monkeypatch.setattr("o3d_schrodinger.files.disk_full", lambda folder: True)
    return calls


def test_a_full_disk_names_the_file_and_leaves_no_partial_file(tmp_path, monkeypatch, capfd):
    calls = _full_disk_after(monkeypatch, good=3)
    with pytest.raises(OutputFileError) as info:
        write_dataset(tmp_path / "data")
    failed = calls[3]
    name = os.path.basename(failed).split(".")[1] + ".ply"     # .NAME.ply.XXXX.ply
    assert f"{name}: cannot write" in str(info.value)
    assert "no space left on device" in str(info.value)
    left = sorted(p.name for p in (tmp_path / "data").iterdir())
    assert len(left) == 3 and name not in left and "labels.csv" not in left  # no temporary file
    for p in (tmp_path / "data").iterdir():                  # the files written are whole
        assert len(read_ply(p)["vertices"]) > 0
    assert "RPly" not in capfd.readouterr().err


def test_an_older_file_stays_as_it_was(tmp_path, monkeypatch):
    folder = tmp_path / "data"
    write_dataset(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    _full_disk_after(monkeypatch, good=0)
    with pytest.raises(OutputFileError):
        write_dataset(folder)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_demo_on_a_full_disk_is_one_error_line(tmp_path, monkeypatch, cli):
    _full_disk_after(monkeypatch, good=0)
    code, out, err = cli("demo", "--out", tmp_path / "demo", "--k", "10")
    assert code == 1
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and ".ply: cannot write" in lines[0]
    assert "no space left on device" in lines[0]
