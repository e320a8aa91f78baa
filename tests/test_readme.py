"""Every Python block of the README and of the pages under ``docs/`` runs as written, each on
its own, from the folder of the demo's data (the embedded data set ``o3d-schrodinger demo``
writes to ``o3ds-demo/data``)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from conftest import ROOT
from shape_folders import cli_env  # noqa: E402

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCKS = [(page.relative_to(ROOT).as_posix(), number + 1, block)
          for page in PAGES
          for number, block in enumerate(re.findall(r"^```python\n(.*?)^```",
                                                    page.read_text(encoding="utf-8"),
                                                    re.MULTILINE | re.DOTALL))]


def test_the_readme_has_python_blocks():
    assert sum(1 for page, _, _ in BLOCKS if page == "README.md") >= 1
    assert len(BLOCKS) >= 3


@pytest.fixture(scope="module")
def demo_data(tmp_path_factory):
    from o3d_schrodinger.retrieval.measuring.datasets import write_dataset

    return write_dataset(tmp_path_factory.mktemp("o3ds-demo") / "data")


@pytest.mark.slow
@pytest.mark.parametrize("page, number, block", BLOCKS, ids=[f"{p}:{n}" for p, n, _ in BLOCKS])
def test_readme_block_runs_as_written(demo_data, page, number, block, tmp_path):
    script = tmp_path / f"block{number}.py"
    script.write_text(block, encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=str(demo_data), env=cli_env(),
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{page} block {number}:\n{block}\n{r.stderr[-3000:]}"
