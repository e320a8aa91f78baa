"""Every Python block of the README runs as written, each on its own, from the folder of the
demo's data (the embedded data set ``o3d-schrodinger demo`` writes to ``o3ds-demo/data``)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from conftest import ROOT
from shape_folders import cli_env  # noqa: E402

BLOCKS = re.findall(r"^```python\n(.*?)^```", (ROOT / "README.md").read_text(encoding="utf-8"),
                    re.MULTILINE | re.DOTALL)


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 2


@pytest.fixture(scope="module")
def demo_data(tmp_path_factory):
    from o3d_schrodinger.retrieval.measuring.datasets import write_dataset

    return write_dataset(tmp_path_factory.mktemp("o3ds-demo") / "data")


@pytest.mark.slow
@pytest.mark.parametrize("number", range(len(BLOCKS)))
def test_readme_block_runs_as_written(demo_data, number, tmp_path):
    script = tmp_path / f"block{number}.py"
    script.write_text(BLOCKS[number], encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=str(demo_data), env=cli_env(),
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"README block {number + 1}:\n{BLOCKS[number]}\n{r.stderr[-3000:]}"
