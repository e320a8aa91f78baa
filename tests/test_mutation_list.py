"""The mutation check's list stays applicable: each snippet occurs exactly once in its file, and
its tests exist (``bash scripts/mutants`` itself runs the mutants; this keeps the list honest
between runs)."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("mutants", ROOT / "scripts" / "mutants.py")
mutants = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("mutants", mutants)  # its dataclass looks itself up there
_spec.loader.exec_module(mutants)


def test_at_least_twenty_distinct_mutants():
    names = [m.name for m in mutants.MUTANTS]
    assert len(names) >= 20 and len(set(names)) == len(names)
    assert all(m.find != m.replace for m in mutants.MUTANTS)


@pytest.mark.parametrize("m", mutants.MUTANTS, ids=lambda m: m.name)
def test_mutant_applies(m):
    assert mutants.check_mutant(m) is None, mutants.check_mutant(m)


def test_a_stale_snippet_is_reported(tmp_path):
    m = mutants.MUTANTS[0]
    (tmp_path / m.file).parent.mkdir(parents=True)
    (tmp_path / m.file).write_text("nothing of the snippet here\n")
    assert "occurs 0 times" in mutants.check_mutant(m, root=tmp_path)
