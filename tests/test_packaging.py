"""The package as users get it: the kernels travel with it and the command is installed."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import IN_CI, ROOT


def test_kernel_sources_found_outside_the_checkout(tmp_path):
    """Imported from another working directory, the package still finds its .cl sources."""
    code = ("import pathlib, o3d_schrodinger as pkg, o3d_schrodinger.discretization.opencl as o; d = o.kernel_dir(); "
            "print(pathlib.Path(pkg.__file__).resolve().parent); print(d); "
            "print(sorted(p.name for p in d.glob('*.cl')))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    package, where, names = r.stdout.strip().splitlines()
    assert "gradient.cl" in names and "laplacian.cl" in names
    if Path(package) != ROOT / "o3d_schrodinger":
        # a regular install: the kernels are inside the installed package
        assert Path(where).resolve() == Path(package) / "kernels"
    elif IN_CI:
        pytest.fail("CI must test a regular (non-editable) install, as scripts/setup makes")


def test_console_script_is_installed():
    exe = shutil.which("o3d-schrodinger", path=str(Path(sys.executable).parent))
    if exe is None:
        if IN_CI:
            pytest.fail("the o3d-schrodinger command is not installed in the environment")
        pytest.skip("o3d-schrodinger command not installed in this environment")
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "describe" in r.stdout


def test_installed_kernels_are_the_checkout_sources(tmp_path):
    """The copy inside the installed package is the checkout's, byte for byte, every .cl file.

    Asked from outside the checkout: inside it the test process imports the checkout, whose
    ``kernel_dir()`` is ``kernels/`` itself, and the comparison would be a file with itself."""
    code = "import o3d_schrodinger.discretization.opencl as o; print(o.kernel_dir().resolve())"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    installed = Path(r.stdout.strip().splitlines()[-1])
    checkout = (ROOT / "kernels").resolve()
    if installed == checkout:
        message = "an editable install: the installed kernels are the checkout's own files"
        if IN_CI:
            pytest.fail(message + " (CI must test a regular install, as scripts/setup makes)")
        pytest.skip(message)
    sources = sorted(p.name for p in checkout.glob("*.cl"))
    assert sources and sorted(p.name for p in installed.glob("*.cl")) == sources
    stale = [n for n in sources if (installed / n).read_bytes() != (checkout / n).read_bytes()]
    assert not stale, f"the installed package has stale kernels {stale}: reinstall (scripts/setup)"


def test_project_urls_say_where_the_documentation_and_source_are():
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    urls = meta.get("urls", {})
    assert {"Documentation", "Source", "Issues"} <= set(urls)
    assert all(u.startswith("https://") and " " not in u for u in urls.values())
