"""Importing any module of the package changes nothing in the process.

``--doctest-modules`` (pyproject.toml) imports every module, and so does any program that imports
the library; an import must not print, write files, start threads, change the environment, the
working directory, BLAS thread limits, ``warnings.showwarning``, ``sys.excepthook`` or logging."""

import json
import os
import subprocess
import sys

from conftest import ROOT

PROBE = r"""
import importlib, json, logging, os, pkgutil, sys, threading, warnings
# numpy's and scipy's BLAS are loaded before the package, so their thread limits can be compared
import numpy, scipy.linalg, scipy.sparse.linalg
from threadpoolctl import threadpool_info

def blas():
    return sorted((i["internal_api"], i["num_threads"]) for i in threadpool_info())

before = dict(env=dict(os.environ), cwd=os.getcwd(), threads=threading.active_count(), blas=blas(),
              showwarning=warnings.showwarning, excepthook=sys.excepthook,
              handlers=list(logging.getLogger().handlers), level=logging.getLogger().level)
import o3d_schrodinger as pkg
names = sorted(m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
               if m.name.rsplit(".", 1)[-1] != "__main__")
for name in names:
    importlib.import_module(name)
changed = [key for key, now in (("env", dict(os.environ)), ("cwd", os.getcwd()),
                                ("threads", threading.active_count()), ("blas", blas()),
                                ("handlers", list(logging.getLogger().handlers)),
                                ("level", logging.getLogger().level)) if now != before[key]]
changed += [key for key, now in (("showwarning", warnings.showwarning), ("excepthook", sys.excepthook))
            if now is not before[key]]
sys.stdout.write("\n" + json.dumps({"modules": names, "changed": changed}))
"""


def test_importing_every_module_has_no_side_effects(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", PROBE], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    printed, _, report = r.stdout.rpartition("\n")
    result = json.loads(report)
    assert len(result["modules"]) >= 10                   # the walk really found the package
    assert "o3d_schrodinger.cli.main" in result["modules"]
    assert result["changed"] == []
    assert printed == "" and r.stderr == ""               # nothing printed on import
    assert list(tmp_path.iterdir()) == []                 # nothing written to the working directory


READ_PLY = r"""
import sys
from o3d_schrodinger.io.mesh import as_mesh
md = as_mesh(sys.argv[1])
print(md.n, md.triangles.shape[0], md.colors is not None, "open3d" in sys.modules)
"""


def test_a_ply_file_is_checked_without_importing_open3d(tmp_path):
    # our own PLY reader feeds the checks directly: a process that describes one file does not
    # pay Open3D's import (1-2 s)
    ply = tmp_path / "tet.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                   "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                   "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n0 0 1 255 255 255\n"
                   "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", READ_PLY, str(ply)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["4", "4", "True", "False"]
