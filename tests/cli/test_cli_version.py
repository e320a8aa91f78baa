"""``o3d-schrodinger --version``."""

from __future__ import annotations

import subprocess
import sys

import pytest

import o3d_schrodinger
from o3d_schrodinger.cli.main import main


def test_version_flag_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"o3d-schrodinger {o3d_schrodinger.__version__}"


def test_version_from_the_module_entry_point():
    proc = subprocess.run([sys.executable, "-m", "o3d_schrodinger", "--version"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.split() == ["o3d-schrodinger",
                                                            o3d_schrodinger.__version__]
