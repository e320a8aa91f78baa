"""The memory refusal's hints point the right way: every target it suggests (a smaller k, a
decimation) fits by the same estimate, a decimation is to fewer vertices than the mesh has, and
when not even the smallest mesh fits it says that the machine (or O3DS_MEMORY) is the limit."""

from __future__ import annotations

import re

import pytest

from o3d_schrodinger import describe, memory
from o3d_schrodinger.errors import InsufficientMemoryError

from conftest import icosphere


@pytest.mark.parametrize("n, k, gib", [(182, 10, 0.1), (182, 100, 0.26), (30_000, 100, 0.4),
                                       (2_000_000, 100, 8.0), (500_000, 100, 1.5),
                                       (10_000_000, 50, 4.0)])
def test_every_suggested_target_fits(monkeypatch, n, k, gib):
    monkeypatch.setenv(memory.MEMORY_ENV, str(gib))
    budget = memory.HEADROOM * gib * 2 ** 30
    with pytest.raises(InsufficientMemoryError) as info:
        memory.check(n, k, source="m.ply")
    text = str(info.value)
    for kk in re.findall(r"use --k (\d+)", text):
        assert memory.estimate(n, int(kk))["total"] <= budget
    for target in re.findall(r"decimate the mesh to about ([\d,]+) vertices", text):
        target = int(target.replace(",", ""))
        assert k + 2 <= target < n and memory.estimate(target, k)["total"] <= budget
    if "--k" not in text and "decimate" not in text:
        assert f"{memory.MEMORY_ENV}={gib} allows only that" in text and "no mesh fits" in text


def test_a_tiny_mesh_is_not_told_to_grow(monkeypatch):
    v, f = icosphere(2)                                   # 162 vertices
    monkeypatch.setenv(memory.MEMORY_ENV, "0.1")
    with pytest.raises(InsufficientMemoryError, match="no mesh fits; O3DS_MEMORY=0.1") as info:
        describe((v, f), potential="none", k=10, backend="numpy")
    assert "decimate" not in str(info.value) and "1,000" not in str(info.value)
