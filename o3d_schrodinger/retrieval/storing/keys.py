"""The key of a signature's parameters: what the cache's entries and an index are filed under.

:func:`params_key` hashes every option that can shape a signature
(:func:`o3d_schrodinger.parameters.key_options`: the options table's
:attr:`~o3d_schrodinger.parameters.Parameter.signature`, the same table that decides whether two
signatures may be compared), the package version and the versions of the entry layout and of
the numerics. The options that change no signature (``threads``, ``backend``,
``keep_eigenvectors``) are left out, so they share an entry.
"""

from __future__ import annotations

import hashlib
import json

from o3d_schrodinger._version import __version__
from o3d_schrodinger.parameters import DEFAULTS, key_options
from o3d_schrodinger.retrieval.storing.cache import json_default

__all__ = ["normalize_params", "params_key"]

#: Bump when the layout of a cache entry or the rule of the key changes (2: digest and
#: params_key in the entry; 3: the options table's rule, smoothing kept for every potential;
#: 4: the entry's content digest).
_CACHE_FORMAT = 4
#: Bump when the numbers a signature is computed from change within one version (2: the eigen-
#: solver's shift inside the spectrum, eigenvalues within 1e-11 of the previous ones), so an
#: entry computed by the earlier code is not read as this code's.
_NUMERICS = 2


def normalize_params(params) -> dict:
    """The options of ``params`` that can shape its signature
    (:func:`o3d_schrodinger.parameters.key_options`), checked, with every
    :func:`~o3d_schrodinger.describe` default filled in (``t0=None`` becomes the current default
    value); ``TypeError`` for a name ``describe`` does not take.

    Parameters
    ----------
    params : dict or None
        :func:`~o3d_schrodinger.describe` keyword arguments (None: all defaults).

    Returns
    -------
    dict
        A new dict.

    Raises
    ------
    TypeError
        ``params`` not a dict, or a name ``describe`` does not take.
    ValueError
        A value out of range (an unknown ``potential``, ``k=0``, ...).
    """
    if params is None:
        params = {}
    if not isinstance(params, dict):
        raise TypeError(f"params must be a dict of describe() keywords, got {type(params).__name__}")
    unknown = sorted(set(params) - set(DEFAULTS))
    if unknown:
        raise TypeError(f"params has names describe() does not take: {unknown}; "
                        f"expected some of {sorted(DEFAULTS)}")
    return key_options(params)


def params_key(params: dict) -> str:
    """Stable hash (16 hex digits of SHA-256) of the signature parameters.

    The hashed text is the JSON (sorted keys) of :func:`normalize_params` plus the package
    version, so ``{}`` and ``{"k": 100}`` give the same key while the default is 100, and a new
    default or a new version gives a new key.

    Parameters
    ----------
    params : dict or None
        :func:`~o3d_schrodinger.describe` keyword arguments.

    Returns
    -------
    str

    Raises
    ------
    TypeError
        As :func:`normalize_params`, or a value that is not JSON-able (see
        :func:`~o3d_schrodinger.retrieval.storing.cache.json_default`).
    ValueError
        As :func:`normalize_params`.

    Examples
    --------
    >>> params_key({}) == params_key({"k": 100, "threads": 2}), len(params_key({}))
    (True, 16)
    """
    payload = {"params": normalize_params(params), "version": __version__, "format": _CACHE_FORMAT,
               "numerics": _NUMERICS}
    text = json.dumps(payload, sort_keys=True, default=json_default)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
