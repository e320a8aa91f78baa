"""``potential()``'s inputs: V >= 0 is promised, so a negative or NaN gradient or intensity is an
error, as are a missing field or a strength that is not a number; never a TypeError from inside
NumPy or a negative V."""

from __future__ import annotations

import numpy as np
import pytest

from o3d_schrodinger.discretization.operators import potential


@pytest.mark.parametrize("name, field", [("gradient", "gradient"), ("log-gradient", "gradient"),
                                         ("intensity", "intensity"),
                                         ("log-intensity", "intensity")])
@pytest.mark.parametrize("bad, what", [(-1.0, "1 negative"), (np.nan, "1 NaN"),
                                       (np.inf, "1 infinite")])
def test_negative_or_nan_fields_are_errors(name, field, bad, what):
    with pytest.raises(ValueError, match=rf"{field} must be finite and >= 0 .*{what}.*first at \[1\]"):
        potential(name, **{field: [0.5, bad, 0.2]}, alpha=1.0, beta=1.0)


def test_valid_fields_give_v_at_least_zero():
    V = potential("gradient", gradient=[0.0, 2.0], alpha=3.0, beta=0.5)
    np.testing.assert_array_equal(V, [0.0, 3.0])
    assert potential("log-intensity", intensity=[0.0, 1.0], alpha=1.0).min() >= 0


def test_none_needs_something_to_size_its_zeros():
    with pytest.raises(TypeError, match=r"potential\('none'\) is zero on every vertex: give "
                                        "gradient= or intensity="):
        potential("none")
    np.testing.assert_array_equal(potential("none", intensity=[0.1, 0.2, 0.3]), np.zeros(3))


@pytest.mark.parametrize("kw, message", [
    (dict(alpha="1"), "alpha must be a number, got str '1'"),
    (dict(alpha=1.0, beta="2"), "beta must be a number, got str '2'"),
    (dict(alpha=True), "alpha must be a number, got bool"),
])
def test_strengths_must_be_numbers(kw, message):
    with pytest.raises(TypeError, match=message):
        potential("log-gradient", gradient=[0.5], **kw) if "beta" in kw else \
            potential("intensity", intensity=[0.5], **kw)


def test_a_missing_field_is_named():
    with pytest.raises(TypeError, match=r"potential\('gradient'\) needs gradient="):
        potential("gradient", intensity=[0.5], alpha=1.0, beta=1.0)
    with pytest.raises(TypeError, match="intensity must be a 1-D array of numbers"):
        potential("intensity", intensity=[[0.5]], alpha=1.0)
