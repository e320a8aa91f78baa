"""The "must run in CI" gates: a missing requirement fails under CI and skips elsewhere, and the
CI script really sets CI before it runs the tests."""

import os
import re
import subprocess
import sys

import pytest

import conftest
from conftest import ROOT, require_module


def test_require_module_returns_the_module():
    assert require_module("json", "always there") is sys.modules["json"]


@pytest.mark.parametrize("in_ci, outcome", [(True, pytest.fail.Exception), (False, pytest.skip.Exception)])
def test_require_module_fails_in_ci_and_skips_elsewhere(monkeypatch, in_ci, outcome):
    monkeypatch.setattr(conftest, "IN_CI", in_ci)
    with pytest.raises(outcome, match="no_such_module_o3ds.*the reason"):
        require_module("no_such_module_o3ds", "the reason")


@pytest.mark.parametrize("value, expected", [("1", True), ("true", True), ("yes", True),
                                             ("", False), ("0", False), ("false", False),
                                             ("False", False), (None, False)])
def test_ci_variable_is_read_as_documented(value, expected):
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if value is not None:
        env["CI"] = value
    code = f"import sys; sys.path.insert(0, {str(ROOT / 'tests')!r}); import conftest; print(conftest.IN_CI)"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(expected)


def test_ci_script_sets_ci_before_running_the_tests():
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()
             if ln.strip() and not ln.strip().startswith("#")]
    pytest_at = next(i for i, ln in enumerate(lines) if re.search(r"-m pytest\b", ln))
    assert any(re.fullmatch(r"export CI=1", ln) for ln in lines[:pytest_at])
    assert not any(re.match(r"(export |unset )?CI=", ln) or ln.startswith("unset CI")
                   for ln in lines[lines.index("export CI=1") + 1:pytest_at])
